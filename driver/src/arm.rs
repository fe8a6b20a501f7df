//! The driver's arm: how an angle target becomes torque on the rim.
//!
//! A scripted or path-following driver decides where the steering wheel should be; what the
//! plant needs is the torque the hands apply. The arm is modelled as a PID torque controller on
//! the measured steering-wheel angle and rate (from the previous cycle's `PlantTruth`):
//!
//! ```text
//! T = kp (theta_t - theta) + kd (theta_t' - theta') + ki * integral(theta_t - theta) dt,
//! |T| <= torque_limit_nm
//! ```
//!
//! kp and kd are the arm's stiffness and damping (Hogan-style impedance, with the target as the
//! equilibrium point); the integral term stands for the driver's slow visual correction, which
//! is what lets a real driver hold 125 deg against the steering feel's centring torque. The
//! integral is clamped so `ki * integral` never exceeds the limit and stops integrating while the
//! output is saturated in the error's direction (anti-windup). `theta_t'` is the backward
//! difference of the target over one cycle.

/// Arm gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGains {
    /// Stiffness [N m/rad].
    pub kp_nm_rad: f64,
    /// Damping [N m s/rad].
    pub kd_nm_s_rad: f64,
    /// Integral gain [N m/(rad s)].
    pub ki_nm_rad_s: f64,
    /// Torque limit [N m] (> 0).
    pub torque_limit_nm: f64,
}

/// Arm state.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverArm {
    gains: ArmGains,
    /// Integral of the angle error [rad s].
    integral_rad_s: f64,
    /// Target of the previous cycle, for the target rate.
    prev_target_rad: Option<f64>,
}

impl DriverArm {
    /// A relaxed arm (no integral, no previous target).
    pub fn new(gains: ArmGains) -> Self {
        Self {
            gains,
            integral_rad_s: 0.0,
            prev_target_rad: None,
        }
    }

    /// The gains.
    pub fn gains(&self) -> &ArmGains {
        &self.gains
    }

    /// Torque for `target_rad` given the measured angle and rate; `dt_s` is the cycle period.
    pub fn torque(&mut self, target_rad: f64, angle_rad: f64, rate_rad_s: f64, dt_s: f64) -> f64 {
        let g = self.gains;
        let target_rate = match self.prev_target_rad {
            Some(p) if dt_s > 0.0 => (target_rad - p) / dt_s,
            _ => 0.0,
        };
        self.prev_target_rad = Some(target_rad);
        let err = target_rad - angle_rad;
        let unclamped = g.kp_nm_rad * err
            + g.kd_nm_s_rad * (target_rate - rate_rad_s)
            + g.ki_nm_rad_s * self.integral_rad_s;
        let lim = g.torque_limit_nm;
        let out = unclamped.clamp(-lim, lim);
        let saturated_same_way = out != unclamped && err * unclamped > 0.0;
        if g.ki_nm_rad_s > 0.0 && dt_s > 0.0 && !saturated_same_way {
            let max_i = lim / g.ki_nm_rad_s;
            self.integral_rad_s = (self.integral_rad_s + err * dt_s).clamp(-max_i, max_i);
        }
        out
    }

    /// Keeps the integral, forgets the previous target (used when the measurement is missing).
    pub fn forget_target(&mut self) {
        self.prev_target_rad = None;
    }
}
