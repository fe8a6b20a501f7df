//! Front-wheel motor sliding-mode controller (eq 72-85, fixed per docs/physics.md F6, F8, F9), and
//! the command filter that turns the road-wheel command into a smooth desired trajectory.
//!
//! Model (eq 72-75 with F6): J_w delta'' + B_w delta' + T_f = r_s tau_M - T_a,
//! tau_M = K kappa i, v = K omega_sh + R i, omega_sh = r_s delta' (rigid), so
//!
//! delta'' = b v + f,  b = r_s kappa K / (R J_w),
//! f = -(B_w/J_w) delta' - (r_s^2 kappa K^2/(R J_w)) delta' - (T_f + T_a)/J_w.
//!
//! Surface (Slotine form, F8): S = (delta' - delta_d') + lambda_2 (delta - delta_d). Law:
//! v = (1/b)(-f_hat - lambda_2 (delta' - delta_d') + delta_d'') - (1/b)(F + eta) sat(S/phi_2),
//! with f_hat from the measured rate and aligning torque, the estimated friction
//! T_f0 tanh(delta'/eps) (F10), and F = F_abs + F_rel |f_hat| bounding |f - f_hat| (eq 77).
//! Outside the layer S S' <= -eta |S| (eq 89). The voltage is then limited to the window
//! K r_s delta' +/- R I_max that keeps the motor torque below its 15 N m rating, and clamped
//! to +/-42 V.
//!
//! [`CommandFilter`] is a critically damped second-order filter with angle and rate limits: it
//! gives delta_d, delta_d' and delta_d'' that the SMC needs without differentiating a noisy
//! command (the AFS output contains the measured yaw rate).

use crate::config::FrontWheelConfig;
use crate::util::{clamp_abs, sat};

/// The front-wheel SMC (stateless).
#[derive(Debug, Clone, Copy)]
pub struct FrontWheelSmc {
    input_gain: f64,
    viscous_per_inertia: f64,
    inertia: f64,
    friction_nm: f64,
    friction_scale: f64,
    lambda_2: f64,
    eta: f64,
    f_abs: f64,
    f_rel: f64,
    phi_2: f64,
    voltage_limit: f64,
    back_emf_per_rate: f64,
    current_window_v: f64,
}

/// Inputs of one SMC step.
#[derive(Debug, Clone, Copy, Default)]
pub struct FwSmcInput {
    /// Measured road-wheel angle \[rad\].
    pub angle_rad: f64,
    /// Measured (or estimated) road-wheel rate [rad/s].
    pub rate_rad_s: f64,
    /// Measured aligning torque, both wheels [N m].
    pub aligning_torque_nm: f64,
    /// Desired angle delta_d \[rad\].
    pub ref_angle_rad: f64,
    /// Desired rate [rad/s].
    pub ref_rate_rad_s: f64,
    /// Desired acceleration [rad/s^2].
    pub ref_accel_rad_s2: f64,
}

/// Output of one SMC step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FwSmcOutput {
    /// Motor voltage v_w after the limits \[V\].
    pub voltage_v: f64,
    /// The law's voltage before the limits \[V\].
    pub unlimited_v: f64,
    /// Sliding variable S [rad/s].
    pub surface_rad_s: f64,
    /// The model estimate f_hat [rad/s^2].
    pub f_hat_rad_s2: f64,
    /// The robustness bound F + eta used this step [rad/s^2].
    pub switching_gain_rad_s2: f64,
    /// True if the torque window or the voltage clamp cut the output.
    pub limited: bool,
}

impl FrontWheelSmc {
    /// From the configuration.
    pub fn new(c: &FrontWheelConfig) -> Self {
        let (rs, k, r, j, kap) = (
            c.steer_ratio,
            c.motor_constant_nm_a,
            c.armature_resistance_ohm,
            c.inertia_kg_m2,
            c.motor_efficiency,
        );
        let electrical_damping = rs * rs * kap * k * k / r;
        // Current limit from the torque rating with kappa <= 1 taken as 1: conservative.
        let i_max = c.motor_torque_limit_nm / k;
        Self {
            input_gain: rs * kap * k / (r * j),
            viscous_per_inertia: (c.damping_nm_s_rad + electrical_damping) / j,
            inertia: j,
            friction_nm: c.friction_torque_nm,
            friction_scale: c.friction_rate_scale_rad_s,
            lambda_2: c.lambda_2_s,
            eta: c.eta_rad_s2,
            f_abs: c.uncertainty_abs_rad_s2,
            f_rel: c.uncertainty_rel,
            phi_2: c.phi_2_rad_s,
            voltage_limit: c.voltage_limit_v,
            back_emf_per_rate: k * rs,
            current_window_v: if c.motor_torque_limit_nm > 0.0 {
                r * i_max
            } else {
                f64::INFINITY
            },
        }
    }

    /// Input gain b [rad/s^2 per V].
    pub fn input_gain(&self) -> f64 {
        self.input_gain
    }

    /// Boundary-layer thickness phi_2 [rad/s].
    pub fn boundary_layer_rad_s(&self) -> f64 {
        self.phi_2
    }

    /// The model part f_hat of eq 75 (corrected) at a rate and aligning torque [rad/s^2].
    pub fn f_hat(&self, rate_rad_s: f64, aligning_torque_nm: f64) -> f64 {
        let friction = if self.friction_nm == 0.0 {
            0.0
        } else {
            self.friction_nm * (rate_rad_s / self.friction_scale).tanh()
        };
        -self.viscous_per_inertia * rate_rad_s - (friction + aligning_torque_nm) / self.inertia
    }

    /// One step of the law.
    pub fn step(&self, i: &FwSmcInput) -> FwSmcOutput {
        let e = i.angle_rad - i.ref_angle_rad;
        let e_dot = i.rate_rad_s - i.ref_rate_rad_s;
        let s = e_dot + self.lambda_2 * e;
        let f_hat = self.f_hat(i.rate_rad_s, i.aligning_torque_nm);
        let k = self.f_abs + self.f_rel * f_hat.abs() + self.eta;
        let v_hat = (-f_hat - self.lambda_2 * e_dot + i.ref_accel_rad_s2) / self.input_gain;
        let v_law = v_hat - k / self.input_gain * sat(s / self.phi_2);
        let mut v = if v_law.is_finite() { v_law } else { 0.0 };
        if self.current_window_v.is_finite() && i.rate_rad_s.is_finite() {
            let emf = self.back_emf_per_rate * i.rate_rad_s;
            v = v.clamp(emf - self.current_window_v, emf + self.current_window_v);
        }
        let v = clamp_abs(v, self.voltage_limit);
        FwSmcOutput {
            voltage_v: v,
            unlimited_v: v_law,
            surface_rad_s: s,
            f_hat_rad_s2: f_hat,
            switching_gain_rad_s2: k,
            limited: v != v_law,
        }
    }
}

/// Critically damped command filter with angle and rate limits.
#[derive(Debug, Clone, Copy)]
pub struct CommandFilter {
    omega: f64,
    angle_limit: f64,
    rate_limit: f64,
    angle_rad: f64,
    rate_rad_s: f64,
    accel_rad_s2: f64,
}

impl CommandFilter {
    /// From the configuration.
    pub fn new(c: &FrontWheelConfig) -> Self {
        Self {
            omega: c.command_filter_omega_rad_s,
            angle_limit: c.angle_limit_rad,
            rate_limit: c.rate_limit_rad_s,
            angle_rad: 0.0,
            rate_rad_s: 0.0,
            accel_rad_s2: 0.0,
        }
    }

    /// Advances one step towards `command_rad`; returns (delta_d, delta_d', delta_d'').
    pub fn step(&mut self, command_rad: f64, dt_s: f64) -> (f64, f64, f64) {
        let u = clamp_abs(command_rad, self.angle_limit);
        let w = self.omega;
        // Semi-implicit Euler (rate first), stable for omega dt < 1; the rate limit acts on
        // the filter's own rate so delta_d' and delta_d'' stay consistent with delta_d.
        let a = w * w * (u - self.angle_rad) - 2.0 * w * self.rate_rad_s;
        let new_rate = clamp_abs(self.rate_rad_s + a * dt_s, self.rate_limit);
        self.accel_rad_s2 = if dt_s > 0.0 {
            (new_rate - self.rate_rad_s) / dt_s
        } else {
            0.0
        };
        self.rate_rad_s = new_rate;
        self.angle_rad = clamp_abs(self.angle_rad + new_rate * dt_s, self.angle_limit);
        (self.angle_rad, self.rate_rad_s, self.accel_rad_s2)
    }

    /// Sets the filter to the measured wheel (bumpless restart).
    pub fn reset_to(&mut self, angle_rad: f64, rate_rad_s: f64) {
        self.angle_rad = clamp_abs(angle_rad, self.angle_limit);
        self.rate_rad_s = clamp_abs(rate_rad_s, self.rate_limit);
        self.accel_rad_s2 = 0.0;
    }

    /// Current desired angle \[rad\].
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// On the controller's own model (eq 75 with the true f = f_hat + an unknown bounded part
    /// |d| <= F), S S' <= -eta |S| whenever |S| >= phi_2 (eq 89), unless a limit is active.
    #[test]
    fn lyapunov_derivative_is_negative_outside_the_boundary_layer() {
        let c = FrontWheelConfig {
            motor_torque_limit_nm: 0.0,
            voltage_limit_v: 1e9,
            ..Default::default()
        };
        let smc = FrontWheelSmc::new(&c);
        let mut checked = 0;
        for ia in -5..=5 {
            for ir in -5..=5 {
                for it in -2..=2 {
                    for id in [-1.0, -0.5, 0.0, 0.5, 1.0] {
                        let i = FwSmcInput {
                            angle_rad: 0.02 * ia as f64,
                            rate_rad_s: 0.3 * ir as f64,
                            aligning_torque_nm: 60.0 * it as f64,
                            ref_angle_rad: 0.01,
                            ref_rate_rad_s: 0.1,
                            ref_accel_rad_s2: 0.5,
                        };
                        let o = smc.step(&i);
                        let f_hat = smc.f_hat(i.rate_rad_s, i.aligning_torque_nm);
                        let bound = c.uncertainty_abs_rad_s2 + c.uncertainty_rel * f_hat.abs();
                        let f_true = f_hat + id * bound;
                        let accel = smc.input_gain() * o.voltage_v + f_true;
                        let s_dot = accel - i.ref_accel_rad_s2
                            + c.lambda_2_s * (i.rate_rad_s - i.ref_rate_rad_s);
                        let s = o.surface_rad_s;
                        if s.abs() >= c.phi_2_rad_s {
                            assert!(
                                s * s_dot <= -c.eta_rad_s2 * s.abs() + 1e-9,
                                "S {s} S' {s_dot}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn torque_window_and_clamp() {
        let c = FrontWheelConfig::default();
        let smc = FrontWheelSmc::new(&c);
        let i = FwSmcInput {
            ref_angle_rad: 0.3,
            ref_accel_rad_s2: 500.0,
            ..Default::default()
        };
        let o = smc.step(&i);
        // At rest the back-EMF is 0: |v| <= R I_max = 0.21 * 15 / 0.65.
        assert!(o.limited);
        assert_relative_eq!(o.voltage_v, 0.21 * 15.0 / 0.65, epsilon = 1e-12);
        // Moving fast the window moves with the back-EMF but never past +/-42 V.
        let o = smc.step(&FwSmcInput {
            rate_rad_s: 5.0,
            ref_angle_rad: 0.6,
            ..Default::default()
        });
        assert!(o.voltage_v <= 42.0);
        let o = smc.step(&FwSmcInput {
            angle_rad: f64::NAN,
            ..Default::default()
        });
        assert!(o.voltage_v.is_finite());
    }

    #[test]
    fn command_filter_respects_rate_and_angle_limits_and_settles() {
        let c = FrontWheelConfig::default();
        let mut f = CommandFilter::new(&c);
        let mut max_rate: f64 = 0.0;
        let mut last = (0.0, 0.0, 0.0);
        for _ in 0..2000 {
            last = f.step(1.0, 1e-3);
            max_rate = max_rate.max(last.1.abs());
        }
        assert!(max_rate <= c.rate_limit_rad_s + 1e-12);
        assert_relative_eq!(last.0, c.angle_limit_rad, epsilon = 1e-9);
        // Small step: critically damped, no overshoot.
        let mut f = CommandFilter::new(&c);
        let mut peak: f64 = 0.0;
        for _ in 0..1000 {
            peak = peak.max(f.step(0.01, 1e-3).0);
        }
        assert!(peak <= 0.01 * 1.001 && peak > 0.0099);
    }
}
