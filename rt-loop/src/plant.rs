//! The nonlinear cart-pendulum plant, seed eq. 1-2 in the general form, with the
//! effects of [`crate::effects`], integrated by fixed-step RK4 substeps.
//!
//! With the total mass `M = mc + mp`, static moment `S = mp l` and pivot inertia
//! `J = Ip + mp l^2`, Lagrange's equations of the rod on the cart are
//!
//! ```text
//! M xdd + S cos(th) thdd = F - Ffr_c(xd) + S thd^2 sin(th)
//! S cos(th) xdd + J thdd = -Ffr_p(thd) - S g sin(th)
//! ```
//!
//! whose solution by Cramer's rule, with `D = M J - S^2 cos^2(th)`
//! `= (mc+mp) Ip + mc mp l^2 + mp^2 l^2 sin^2(th)`, is exactly seed eq. 1 and 2
//! (paper-reference.md). A tilted track adds `-M g sin(a)` to the first line and
//! turns `sin(th)` into `sin(th + a)` in the second (th is measured from the track's
//! normal, as the encoder on the cart sees it).

use crate::effects::Effects;
use crate::friction;
use crate::params::RigParams;

/// Cart's index in the state vector.
pub const X: usize = 0;
/// Cart velocity.
pub const XD: usize = 1;
/// Rod angle, 0 hanging down.
pub const TH: usize = 2;
/// Rod angular velocity.
pub const THD: usize = 3;
/// Motor-side position of the cable (equals X without cable compliance).
pub const XM: usize = 4;
/// Motor-side velocity.
pub const XMD: usize = 5;
/// Lagged force state (N), used with an actuator lag.
pub const FL: usize = 6;
/// Length of the state vector.
pub const N: usize = 7;

/// The plant's full state.
pub type State = [f64; N];

/// Physical constants precomputed from parameters and effects.
#[derive(Debug, Clone)]
struct Masses {
    /// Translating mass on the cart side of the cable (kg).
    m_cart_side: f64,
    /// Motor-side mass (kg), only used with cable compliance.
    m_motor: f64,
    s: f64,
    j: f64,
    has_rod: bool,
    /// sin and cos of the track tilt, precomputed for the hot path.
    sin_tilt: f64,
    cos_tilt: f64,
}

/// End stops hit during a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StopHits {
    pub count: u32,
}

/// The simulated rig: dynamics plus effects, stepped one control period at a time.
#[derive(Debug, Clone)]
pub struct Plant {
    pub params: RigParams,
    pub effects: Effects,
    pub state: State,
    /// Simulated time (s).
    pub t: f64,
    /// External disturbance force on the cart (N), held over the next step.
    pub disturbance_force_n: f64,
    /// External disturbance torque on the rod (N m), held over the next step.
    pub disturbance_torque_nm: f64,
    /// RK4 substeps per control period.
    pub substeps: u32,
    /// How many times the cart hit an end stop.
    pub stop_hits: StopHits,
    masses: Masses,
    /// Command history for the transport delay: (start time, force) per period.
    delay_buf: Vec<(f64, f64)>,
    delay_head: usize,
    delay_len: usize,
}

/// Default substeps per 0.5 ms period, chosen by the convergence study (README).
pub const DEFAULT_SUBSTEPS: u32 = 2;

impl Plant {
    /// A plant at rest at `x0` (m) and `theta0` (rad).
    pub fn new(params: RigParams, effects: Effects, x0: f64, theta0: f64) -> Self {
        let masses = Self::masses(&params, &effects);
        let dt = params.dt();
        let cap = if effects.actuator_delay_s > 0.0 {
            (effects.actuator_delay_s / dt).ceil() as usize + 3
        } else {
            1
        };
        let mut state = [0.0; N];
        state[X] = x0;
        state[XM] = x0;
        state[TH] = theta0;
        Self {
            params,
            effects,
            state,
            t: 0.0,
            disturbance_force_n: 0.0,
            disturbance_torque_nm: 0.0,
            substeps: DEFAULT_SUBSTEPS,
            stop_hits: StopHits::default(),
            masses,
            delay_buf: vec![(f64::NEG_INFINITY, 0.0); cap],
            delay_head: 0,
            delay_len: 0,
        }
    }

    fn masses(p: &RigParams, e: &Effects) -> Masses {
        let mc = e.cart_mass_kg.unwrap_or_else(|| p.mc());
        let tip = e.tip_mass_kg;
        let has_rod = p.mp > 0.0 || tip > 0.0;
        // A tip mass at distance 2l adds to all three mass properties.
        let s = p.mp * p.l + tip * 2.0 * p.l;
        let j = p.ip + p.mp * p.l * p.l + tip * 4.0 * p.l * p.l;
        let m_motor = if e.cable.is_some() {
            (p.motor_side_mass() * mc / p.mc()).min(0.95 * mc)
        } else {
            0.0
        };
        let (sin_tilt, cos_tilt) = e.track_tilt_rad.sin_cos();
        Masses {
            m_cart_side: mc - m_motor + p.mp + tip,
            m_motor,
            s,
            j,
            has_rod,
            sin_tilt,
            cos_tilt,
        }
    }

    /// Measured-side cart position (m): the motor side of the cable.
    pub fn x_measured_side(&self) -> f64 {
        if self.effects.cable.is_some() {
            self.state[XM]
        } else {
            self.state[X]
        }
    }

    /// Force applied to the cart (N) for a command `u` (N) already through the DAC,
    /// after gain, dead zone and offset.
    #[inline]
    fn shape_force(&self, f: f64) -> f64 {
        let e = &self.effects;
        let f = f * e.force_gain;
        let f = if e.deadzone_n > 0.0 {
            if f.abs() <= e.deadzone_n {
                0.0
            } else {
                f - e.deadzone_n * f.signum()
            }
        } else {
            f
        };
        f + e.force_offset_n
    }

    /// The mean over `[t0, t1]` of the command through the transport delay: the
    /// zero-order-hold history shifted by the delay, integrated exactly. A substep's
    /// stages all use this mean, so that the force's impulse, and every replay of
    /// it, varies continuously with the delay; sampling the shifted step at the
    /// stages would move it only when the switch crosses a stage, and the fit of a
    /// delay would see no gradient.
    #[inline]
    fn delayed_mean(&self, t0: f64, t1: f64, u_now: f64) -> f64 {
        let d = self.effects.actuator_delay_s;
        if d <= 0.0 {
            return u_now;
        }
        let (a, b) = (t0 - d, t1 - d);
        let cap = self.delay_buf.len();
        if b - a < 1e-12 {
            // A point: the newest command that started by then.
            for i in 0..self.delay_len {
                let (start, f) = self.delay_buf[(self.delay_head + cap - 1 - i) % cap];
                if start <= a + 1e-12 {
                    return f;
                }
            }
            return 0.0;
        }
        let mut end = f64::INFINITY;
        let mut sum = 0.0;
        // Newest first: entry i holds from its start to the start of the one after.
        for i in 0..self.delay_len {
            let idx = (self.delay_head + cap - 1 - i) % cap;
            let (start, f) = self.delay_buf[idx];
            let overlap = end.min(b) - start.max(a);
            if overlap > 0.0 {
                sum += f * overlap;
            }
            if start <= a {
                break;
            }
            end = start;
        }
        // Before the oldest command the force was zero.
        sum / (b - a).max(1e-300)
    }

    /// Time derivative of the state under command `u_cmd(t)` (N).
    #[inline]
    fn deriv(&self, s: &State, cmd: f64) -> State {
        let p = &self.params;
        let e = &self.effects;
        let m = &self.masses;
        let mut d = [0.0; N];
        let f_cmd = if e.actuator_lag_s > 0.0 {
            d[FL] = (cmd - s[FL]) / e.actuator_lag_s;
            s[FL]
        } else {
            cmd
        };
        let force = self.shape_force(f_cmd) + self.disturbance_force_n;

        let v = s[XD];
        let mut f_fr = friction::cart(p, v);
        if let Some(x) = &e.extra_cart_friction {
            let level = x.coulomb_n + x.stribeck_n * (-x.stribeck_s_per_m * v.abs()).exp();
            f_fr += level * friction::smooth_sign(v, p.sign_epsilon);
        }
        if let Some(r) = &e.rough_spot {
            if (s[X] - r.center_m).abs() <= 0.5 * r.width_m {
                f_fr += r.force_n * friction::smooth_sign(v, p.sign_epsilon);
            }
        }

        // The force reaching the cart side: directly, or through the cable.
        let f_cart = if let Some(c) = &e.cable {
            let stretch = s[XM] - s[X];
            let f_cable = c.stiffness_n_per_m * stretch + c.damping_ns_per_m * (s[XMD] - s[XD]);
            d[XM] = s[XMD];
            d[XMD] = (force - f_cable) / m.m_motor;
            f_cable
        } else {
            force
        };

        let (sin_a, cos_a) = (m.sin_tilt, m.cos_tilt);
        let mtot = m.m_cart_side;
        let rhs_x = f_cart - f_fr - mtot * p.g * sin_a;
        d[X] = v;
        if m.has_rod {
            let (sn, cs) = s[TH].sin_cos();
            let w = s[THD];
            let f_p = friction::pendulum(p, w) + e.air_drag * w * w.abs();
            // sin(th + a) = sin th cos a + cos th sin a
            let sin_g = sn * cos_a + cs * sin_a;
            let r1 = rhs_x + m.s * w * w * sn;
            let r2 = -f_p - m.s * p.g * sin_g + self.disturbance_torque_nm;
            let inv_det = 1.0 / (mtot * m.j - m.s * m.s * cs * cs);
            d[XD] = (m.j * r1 - m.s * cs * r2) * inv_det;
            d[TH] = w;
            d[THD] = (mtot * r2 - m.s * cs * r1) * inv_det;
        } else {
            d[XD] = rhs_x / mtot;
        }
        if e.cable.is_none() {
            d[XM] = d[X];
            d[XMD] = d[XD];
        }
        d
    }

    /// Advance one control period `dt` (s) holding the command `u` (N) (zero-order hold).
    pub fn step(&mut self, u: f64, dt: f64) {
        if self.effects.actuator_delay_s > 0.0 {
            let cap = self.delay_buf.len();
            self.delay_buf[self.delay_head] = (self.t, u);
            self.delay_head = (self.delay_head + 1) % cap;
            self.delay_len = (self.delay_len + 1).min(cap);
        }
        let n = self.substeps.max(1);
        let h = dt / n as f64;
        for _ in 0..n {
            self.rk4(u, h);
            self.end_stops();
        }
    }

    #[inline]
    fn rk4(&mut self, u: f64, h: f64) {
        let s0 = self.state;
        let t = self.t;
        let cmd = self.delayed_mean(t, t + h, u);
        let k1 = self.deriv(&s0, cmd);
        let k2 = self.deriv(&axpy(&s0, 0.5 * h, &k1), cmd);
        let k3 = self.deriv(&axpy(&s0, 0.5 * h, &k2), cmd);
        let k4 = self.deriv(&axpy(&s0, h, &k3), cmd);
        for i in 0..N {
            self.state[i] = s0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.t = t + h;
    }

    /// Inelastic end stops at `+-track_half_length_m`: the cart stops dead and the rod
    /// keeps the angular momentum about the pivot that the impulse leaves it,
    /// `S cos(th) dv + J dw = 0` (second line of the motion equations, integrated
    /// over the impact).
    fn end_stops(&mut self) {
        let lim = self.params.track_half_length_m;
        let x = self.state[X];
        if x.abs() <= lim {
            return;
        }
        let v = self.state[XD];
        self.state[X] = lim.copysign(x);
        if v * x > 0.0 {
            self.stop_hits.count += 1;
            let dv = -v;
            self.state[XD] = 0.0;
            if self.masses.has_rod && self.masses.j > 0.0 {
                self.state[THD] -= self.masses.s * self.state[TH].cos() * dv / self.masses.j;
            }
            if self.effects.cable.is_none() {
                self.state[XM] = self.state[X];
                self.state[XMD] = 0.0;
            }
        }
    }

    /// Total mechanical energy (J) without friction: kinetic plus potential
    /// (zero with the rod hanging at rest), for the conservation test.
    pub fn energy(&self) -> f64 {
        let s = &self.state;
        let m = &self.masses;
        let ke = 0.5 * m.m_cart_side * s[XD] * s[XD]
            + m.s * s[XD] * s[THD] * s[TH].cos()
            + 0.5 * m.j * s[THD] * s[THD]
            + 0.5 * m.m_motor * s[XMD] * s[XMD];
        let pe = m.s * self.params.g * (1.0 - s[TH].cos());
        let spring = self
            .effects
            .cable
            .map(|c| 0.5 * c.stiffness_n_per_m * (s[XM] - s[X]).powi(2))
            .unwrap_or(0.0);
        ke + pe + spring
    }

    /// Start a run in the middle of a recording (multiple shooting): the commands of
    /// the last periods, oldest first, one per period `dt` (s) before the current
    /// time, fill the transport-delay history, and the lagged force starts at the
    /// lag filter's response to them, so that a delayed or lagged actuator acts from
    /// the first step as it did on the rig.
    pub fn prime_command_history(&mut self, past: &[f64], dt: f64) {
        let n = past.len();
        if self.effects.actuator_delay_s > 0.0 {
            let cap = self.delay_buf.len();
            self.delay_len = 0;
            self.delay_head = 0;
            for (i, &u) in past.iter().enumerate().skip(n.saturating_sub(cap)) {
                let start = self.t - (n - i) as f64 * dt;
                self.delay_buf[self.delay_head] = (start, u);
                self.delay_head = (self.delay_head + 1) % cap;
                self.delay_len = (self.delay_len + 1).min(cap);
            }
        }
        if self.effects.actuator_lag_s > 0.0 {
            // Exact discretisation of tau dF/dt = Fcmd - F over each held period,
            // the command delayed as the plant delays it.
            let a = (-dt / self.effects.actuator_lag_s).exp();
            let lag = (self.effects.actuator_delay_s / dt).round() as usize;
            let mut f = 0.0;
            for &u in &past[..n.saturating_sub(lag)] {
                f = a * f + (1.0 - a) * u;
            }
            self.state[FL] = f;
        }
    }

    /// The force the actuator applies now (N) after the command `u_prev` (N) held over
    /// the last period: through the transport delay's history and the lag's state as
    /// primed ([`Plant::prime_command_history`]), then gain, dead zone and offset.
    /// A multiple-shooting start needs it for the cable's stretch, which carries
    /// this force, not the command.
    pub fn applied_force(&self, u_prev: f64) -> f64 {
        let f = if self.effects.actuator_lag_s > 0.0 {
            self.state[FL]
        } else {
            // The newest command started by `t - delay`: `u_prev` without a delay.
            self.delayed_mean(self.t - 1e-9, self.t - 1e-9, u_prev)
        };
        self.shape_force(f)
    }

    /// The state derivative at the current state for a held command: used by the
    /// linearisation check (numerical Jacobian) and the diagnosis.
    pub fn derivative(&self, s: &State, u: f64) -> State {
        self.deriv(s, self.delayed_mean(self.t, self.t, u))
    }
}

#[inline]
fn axpy(s: &State, a: f64, k: &State) -> State {
    let mut out = *s;
    for i in 0..N {
        out[i] += a * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::FrictionLaw;

    fn frictionless() -> RigParams {
        RigParams {
            cart_friction: FrictionLaw::Linear,
            pendulum_friction: FrictionLaw::Linear,
            b: 0.0,
            k: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn energy_is_conserved_without_friction() {
        let mut plant = Plant::new(frictionless(), Effects::default(), 0.0, 1.0);
        let e0 = plant.energy();
        let dt = plant.params.dt();
        for _ in 0..20_000 {
            plant.step(0.0, dt);
        }
        let e1 = plant.energy();
        assert!(
            ((e1 - e0) / e0).abs() < 1e-6,
            "energy drifted from {e0} to {e1} over 10 s"
        );
        assert_eq!(plant.stop_hits.count, 0);
    }

    #[test]
    fn small_oscillation_period_matches_linear_model() {
        // Frictionless linear model about hanging down: the rod's eigenvalue is
        // w^2 = (mc+mp) mp l g / q with q = (mc+mp) Ip + mc mp l^2 (eq. 10, b = k = 0).
        let p = frictionless();
        let (mc, mp, l, ip) = (p.mc(), p.mp, p.l, p.ip);
        let q = (mc + mp) * ip + mc * mp * l * l;
        let w = ((mc + mp) * mp * l * p.g / q).sqrt();
        let period = 2.0 * std::f64::consts::PI / w;
        let mut plant = Plant::new(p, Effects::default(), 0.0, 1e-3);
        let dt = plant.params.dt();
        let mut crossings = Vec::new();
        let mut prev = plant.state[TH];
        for k in 0..40_000 {
            plant.step(0.0, dt);
            let th = plant.state[TH];
            if prev > 0.0 && th <= 0.0 {
                // Linear interpolation of the down-crossing time.
                let frac = prev / (prev - th);
                crossings.push((k as f64 + frac) * dt);
            }
            prev = th;
        }
        let measured =
            (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        assert!(
            ((measured - period) / period).abs() < 1e-4,
            "period {measured} s vs linear {period} s"
        );
    }

    #[test]
    fn end_stop_holds_the_cart() {
        let mut plant = Plant::new(RigParams::default(), Effects::default(), 0.0, 0.0);
        let dt = plant.params.dt();
        for _ in 0..4000 {
            plant.step(10.0, dt);
        }
        assert!((plant.state[X] - 0.15).abs() < 1e-12);
        assert!(plant.stop_hits.count >= 1);
    }

    /// Cart position (m) after a force pulse of 10 periods through `delay_s`.
    fn pulse_through_delay(delay_s: f64) -> f64 {
        let effects = Effects {
            actuator_delay_s: delay_s,
            ..Effects::default()
        };
        let mut plant = Plant::new(frictionless(), effects, 0.0, 0.0);
        let dt = plant.params.dt();
        for k in 0..40 {
            plant.step(if k < 10 { 5.0 } else { 0.0 }, dt);
        }
        plant.state[X]
    }

    #[test]
    fn a_transport_delay_acts_continuously_in_its_length() {
        // Delays a tenth of a substep apart: each moves the cart less than the one
        // before, by about the same amount (the fit of a delay needs a gradient).
        let xs: Vec<f64> = (0..12)
            .map(|i| pulse_through_delay(1.0e-3 + i as f64 * 25e-6))
            .collect();
        let steps: Vec<f64> = xs.windows(2).map(|w| w[0] - w[1]).collect();
        assert!(steps.iter().all(|&d| d > 0.0), "{xs:?}");
        let (lo, hi) = steps
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        assert!(hi < 1.5 * lo, "{steps:?}");
        // And a delay of whole periods is the same pulse later: same impulse.
        let late = pulse_through_delay(2.0 * frictionless().dt());
        assert!(late > 0.0 && late < pulse_through_delay(0.0));
    }

    #[test]
    fn the_applied_force_is_the_command_through_the_actuators_effects() {
        let dt = RigParams::default().dt();
        let primed = |effects: Effects, past: &[f64]| {
            let mut plant = Plant::new(RigParams::default(), effects, 0.0, 0.0);
            plant.t = 1.0;
            plant.prime_command_history(past, dt);
            plant.applied_force(past[past.len() - 1])
        };
        // Gain, then dead zone, then offset: 0.8 * 3 N - 1 N + 0.25 N.
        let shaped = Effects {
            force_gain: 0.8,
            deadzone_n: 1.0,
            force_offset_n: 0.25,
            ..Effects::default()
        };
        assert!((primed(shaped, &[3.0]) - 1.65).abs() < 1e-12);
        // A 2 ms delay applies the command of 4 periods before (2 N, then 5 N since).
        let delayed = Effects {
            actuator_delay_s: 2e-3,
            ..Effects::default()
        };
        let past = [2.0, 2.0, 2.0, 2.0, 5.0, 5.0, 5.0, 5.0];
        assert_eq!(primed(delayed, &past), 2.0);
        // A lag applies its filter's state: part way from 0 to a held 4 N.
        let lagged = Effects {
            actuator_lag_s: 5e-3,
            ..Effects::default()
        };
        let f = primed(lagged, &[4.0; 10]);
        let want = 4.0 * (1.0 - (-10.0 * dt / 5e-3).exp());
        assert!((f - want).abs() < 1e-9, "{f} vs {want}");
    }
}
