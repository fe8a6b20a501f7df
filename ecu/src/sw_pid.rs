//! Steering-wheel motor PID (eq 67-71, gains docs/physics.md 5.1/S8): makes the steering wheel
//! follow the feel reference angle delta_sd.
//!
//! u = K_p e + K_i integral(e) + K_d s/(tau_d s + 1) e, e = delta_sd - theta_sw, in the
//! coordinates of a positive plant; the motor voltage is v_s = plant_sign * u, because with the
//! paper's gyrator signs (eq 27/28, Table 3 m4 < 0) a positive voltage turns the wheel
//! negatively (docs/physics.md S3). The derivative is filtered at 200 Hz (tau_d = 1/(2 pi 200)),
//! discretised by backward Euler (stable for any tau_d). A torque feedforward adds the voltage
//! that holds the column torque the feel model asks the motor for (see
//! `SwPidConfig::feedforward_v_per_nm`), so the PID only corrects residuals. Anti-windup is conditional integration:
//! the integrator does not integrate while the output is clamped at +/-12 V and the error would
//! push it further into the clamp, and it is itself bounded by the clamp.

use crate::config::SwPidConfig;
use crate::util::clamp_abs;

/// The steering-wheel PID.
#[derive(Debug, Clone, Copy)]
pub struct SteerWheelPid {
    kp: f64,
    ki: f64,
    kd: f64,
    tau_d_s: f64,
    limit_v: f64,
    sign: f64,
    ff_gain: f64,
    integral_v: f64,
    derivative_v: f64,
    prev_error: Option<f64>,
}

/// One PID step's result.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PidOutput {
    /// Motor voltage v_s after the clamp \[V\].
    pub voltage_v: f64,
    /// Unclamped output in positive-plant coordinates \[V\].
    pub unclamped_v: f64,
    /// True if the clamp was active.
    pub saturated: bool,
}

impl SteerWheelPid {
    /// From the configuration.
    pub fn new(c: &SwPidConfig) -> Self {
        Self {
            kp: c.kp_v_rad,
            ki: c.ki_v_rad_s,
            kd: c.kd_v_s_rad,
            tau_d_s: 1.0 / (2.0 * std::f64::consts::PI * c.derivative_filter_hz),
            limit_v: c.voltage_limit_v,
            sign: c.plant_sign,
            ff_gain: c.feedforward_v_per_nm,
            integral_v: 0.0,
            derivative_v: 0.0,
            prev_error: None,
        }
    }

    /// One step of `dt_s` with reference and measured angle \[rad\] and a feedforward column
    /// torque the motor must hold [N m] (0 for a pure PID).
    pub fn step(
        &mut self,
        reference_rad: f64,
        measured_rad: f64,
        hold_torque_nm: f64,
        dt_s: f64,
    ) -> PidOutput {
        let e = reference_rad - measured_rad;
        if !e.is_finite() || dt_s.is_nan() || dt_s <= 0.0 {
            // Bad numbers: hold the integrator, command nothing this cycle.
            return PidOutput::default();
        }
        // Positive voltage x plant_sign turns the wheel positively; the holding torque resists
        // the driver, i.e. acts like a negative-turning command in positive-plant coordinates.
        let ff = if hold_torque_nm.is_finite() {
            -self.ff_gain * hold_torque_nm
        } else {
            0.0
        };
        let prev = self.prev_error.unwrap_or(e);
        self.derivative_v =
            (self.tau_d_s * self.derivative_v + self.kd * (e - prev)) / (self.tau_d_s + dt_s);
        self.prev_error = Some(e);
        let p = self.kp * e;
        let candidate = self.integral_v + self.ki * e * dt_s;
        let u_try = ff + p + candidate + self.derivative_v;
        // Conditional integration: integrate unless that drives the clamped output further out.
        if !(u_try.abs() > self.limit_v && u_try * e > 0.0) {
            self.integral_v = clamp_abs(candidate, self.limit_v);
        }
        let u = ff + p + self.integral_v + self.derivative_v;
        let clamped = clamp_abs(u, self.limit_v);
        PidOutput {
            voltage_v: self.sign * clamped,
            unclamped_v: u,
            saturated: clamped != u,
        }
    }

    /// Clears integrator and derivative memory (bumpless restart after a passive phase).
    pub fn reset(&mut self) {
        self.integral_v = 0.0;
        self.derivative_v = 0.0;
        self.prev_error = None;
    }

    /// Integrator state \[V\].
    pub fn integral_v(&self) -> f64 {
        self.integral_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Against the continuous law for a ramp error e(t) = r t: P + I + filtered D in closed form.
    #[test]
    fn pid_matches_its_continuous_law_on_a_ramp() {
        let c = SwPidConfig::default();
        let mut pid = SteerWheelPid::new(&c);
        let (dt, r) = (1e-4, 0.01);
        let tau = 1.0 / (2.0 * std::f64::consts::PI * c.derivative_filter_hz);
        let mut out = PidOutput::default();
        let n = 2000;
        for k in 0..=n {
            out = pid.step(r * k as f64 * dt, 0.0, 0.0, dt);
        }
        let t = n as f64 * dt;
        let expected = c.kp_v_rad * r * t
            + c.ki_v_rad_s * r * t * t / 2.0
            + c.kd_v_s_rad * r * (1.0 - (-t / tau).exp());
        // backward-Euler integral and derivative: O(dt) differences only
        assert_relative_eq!(out.unclamped_v, expected, max_relative = 2e-3);
        assert_relative_eq!(out.voltage_v, -expected, max_relative = 2e-3); // plant sign -1
    }

    /// A persistent error saturates the output; the integrator stops where P + I reaches the
    /// clamp instead of winding up, so the output reverses as soon as the error does (a naive
    /// integrator would hold 75 V after 5 s and keep the motor at +12 V).
    #[test]
    fn clamp_and_anti_windup() {
        let c = SwPidConfig {
            plant_sign: 1.0,
            ..Default::default()
        };
        let mut pid = SteerWheelPid::new(&c);
        let e = 0.5; // P alone = 10 V, below the clamp: only the integrator can saturate
        for _ in 0..5000 {
            let o = pid.step(e, 0.0, 0.0, 1e-3);
            assert!(o.voltage_v.abs() <= 12.0);
        }
        assert!(
            pid.integral_v() <= 12.0 - c.kp_v_rad * e + 0.03 + 1e-12,
            "{}",
            pid.integral_v()
        );
        assert!(pid.integral_v() > 1.9);
        let mut o = PidOutput::default();
        for _ in 0..20 {
            o = pid.step(-0.2, 0.0, 0.0, 1e-3);
        }
        assert!(o.voltage_v < 0.0 && !o.saturated, "{o:?}");
        assert_eq!(pid.step(f64::NAN, 0.0, 0.0, 1e-3).voltage_v, 0.0);
    }
}
