//! `--sim-effect [RIG/]NAME:PARAM=VALUE[,PARAM=VALUE]` of `cartpole-lab serve`: physics
//! the simulated rigs' plant has but their declared model (the parameter file, which
//! the precheck and the diagnosis use) leaves out. A teaching rig whose model is
//! wrong in a known way: the diagnosis should find and name it.
//!
//! Effect and parameter names are the mismatch vocabulary of recording-format.md
//! ([`rt_loop::effects::VOCABULARY`]); `RIG/` limits the effect to one simulated rig
//! (`sim-2/actuator_lag:tau_s=0.02`), without it every simulated rig gets it.

use rt_loop::effects::{EffectError, Effects, NamedEffect, VOCABULARY};
use std::str::FromStr;

/// What is wrong with a `--sim-effect` value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimEffectError {
    #[error("the rig name before `/` is empty")]
    EmptyRig,
    #[error("expected [RIG/]NAME:PARAM=VALUE[,PARAM=VALUE]")]
    Shape,
    /// The effect, and the vocabulary's names joined.
    #[error("unknown effect `{0}` (known: {1})")]
    UnknownEffect(String, String),
    #[error("`{0}`: expected PARAM=VALUE")]
    NotAPair(String),
    /// The effect, the parameter, and the effect's parameters joined.
    #[error("effect `{0}` has no parameter `{1}` (its parameters: {2})")]
    UnknownParameter(String, String, String),
    #[error("parameter `{0}`: `{1}` is not a number")]
    NotANumber(String, String),
    #[error(transparent)]
    Effect(#[from] EffectError),
    /// The rig, and the simulated rigs joined.
    #[error("`{0}` is not a simulated rig (the simulated rigs: {1})")]
    UnknownRig(String, String),
}

/// One `--sim-effect` value.
#[derive(Debug, Clone, PartialEq)]
pub struct SimEffect {
    /// The simulated rig it applies to; `None`: all of them.
    pub rig: Option<String>,
    pub effect: NamedEffect,
}

impl FromStr for SimEffect {
    type Err = SimEffectError;

    fn from_str(s: &str) -> Result<Self, SimEffectError> {
        let (rig, rest) = match s.split_once('/') {
            Some((r, rest)) if !r.trim().is_empty() => (Some(r.trim().to_string()), rest),
            Some(_) => return Err(SimEffectError::EmptyRig),
            None => (None, s),
        };
        let (name, params) = rest.split_once(':').ok_or(SimEffectError::Shape)?;
        let name = name.trim();
        let (_, known, _) = VOCABULARY
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| {
                let names: Vec<&str> = VOCABULARY.iter().map(|(n, _, _)| *n).collect();
                SimEffectError::UnknownEffect(name.to_string(), names.join(", "))
            })?;
        let mut pairs = Vec::new();
        for p in params.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = p
                .split_once('=')
                .ok_or_else(|| SimEffectError::NotAPair(p.to_string()))?;
            let k = k.trim();
            if !known.contains(&k) {
                return Err(SimEffectError::UnknownParameter(
                    name.to_string(),
                    k.to_string(),
                    known.join(", "),
                ));
            }
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| SimEffectError::NotANumber(k.to_string(), v.trim().to_string()))?;
            pairs.push((k, v));
        }
        let effect = NamedEffect::new(name, &pairs);
        // The vocabulary's own checks (required parameters, finite, positive mass).
        Effects::from_named(std::slice::from_ref(&effect))?;
        Ok(SimEffect { rig, effect })
    }
}

/// The effects of one simulated rig: those for every rig and those named for it.
pub fn effects_for(list: &[SimEffect], rig: &str) -> Result<Effects, SimEffectError> {
    let named: Vec<NamedEffect> = list
        .iter()
        .filter(|e| e.rig.as_deref().is_none_or(|r| r == rig))
        .map(|e| e.effect.clone())
        .collect();
    Ok(Effects::from_named(&named)?)
}

/// The plant effects of each simulated rig `names` (in order); a `RIG/` that names
/// none of them is an error. Logs what each rig conceals.
pub fn per_rig(list: &[SimEffect], names: &[String]) -> Result<Vec<Effects>, SimEffectError> {
    if let Some(r) = list
        .iter()
        .filter_map(|e| e.rig.as_ref())
        .find(|r| !names.contains(r))
    {
        return Err(SimEffectError::UnknownRig(r.clone(), names.join(", ")));
    }
    names
        .iter()
        .map(|name| {
            let effects = effects_for(list, name)?;
            for e in list
                .iter()
                .filter(|e| e.rig.as_ref().is_none_or(|r| r == name))
            {
                tracing::info!(
                    "rig {name}: its plant has {} {:?}, which its declared model leaves out",
                    e.effect.effect,
                    e.effect.parameters
                );
            }
            Ok(effects)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_rig_an_effect_and_its_parameters() {
        let e: SimEffect = "sim-2/cable_compliance:stiffness_n_per_m=3000,damping_ns_per_m=5"
            .parse()
            .unwrap();
        assert_eq!(e.rig.as_deref(), Some("sim-2"));
        assert_eq!(e.effect.effect, "cable_compliance");
        assert_eq!(e.effect.parameters["stiffness_n_per_m"], 3000.0);
        let all: SimEffect = "actuator_lag:tau_s=0.02".parse().unwrap();
        assert_eq!(all.rig, None);
        let list = [e, all];
        let sim2 = effects_for(&list, "sim-2").unwrap();
        assert_eq!(sim2.actuator_lag_s, 0.02);
        assert_eq!(sim2.cable.unwrap().stiffness_n_per_m, 3000.0);
        let sim1 = effects_for(&list, "sim-1").unwrap();
        assert_eq!((sim1.actuator_lag_s, sim1.cable), (0.02, None));
    }

    #[test]
    fn bad_values_say_why() {
        let err = |s: &str| s.parse::<SimEffect>().unwrap_err().to_string();
        assert!(err("actuator_lag").contains("NAME:PARAM=VALUE"));
        assert!(err("warp_drive:x=1").contains("unknown effect `warp_drive`"));
        assert!(err("actuator_lag:tau=0.02").contains("no parameter `tau`"));
        assert!(err("actuator_lag:tau_s=fast").contains("`fast` is not a number"));
        assert!(err("force_gain_error:").contains("missing parameter `gain`"));
        assert!(err("cart_mass_error:mass_kg=-1").contains("positive"));
        assert!(err("/actuator_lag:tau_s=0.02").contains("rig name"));
        let on_sim3: SimEffect = "sim-3/actuator_lag:tau_s=0.02".parse().unwrap();
        let names = ["sim-1".to_string(), "sim-2".to_string()];
        let e = per_rig(&[on_sim3], &names).unwrap_err().to_string();
        assert!(e.contains("`sim-3` is not a simulated rig"), "{e}");
    }
}
