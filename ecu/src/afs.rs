//! AFS: sliding-mode yaw-rate tracking (eq 53-66, fixed per docs/physics.md A1-A2).
//!
//! On the nominal 2-DOF model (eq 54) gamma' = a21 V_y + a22 gamma + b delta with
//! b = l_f C_f / I_zz, the surface S = gamma - gamma_d (eq 56) and the reaching law
//! S' = -lambda_1 S - beta_1 sat(S/phi_1) (eq 58 with eq 62) give the **total** road-wheel angle
//! (eq 61, docs/physics.md A1)
//!
//! delta = -(1/b) (a21 V_y + a22 gamma - gamma_d' + lambda_1 S + beta_1 sat(S/phi_1)),
//!
//! and the correction is delta_c = delta - delta_f (eq 53, Fig. 22). Implementation choices:
//! delta is clamped to the road-wheel angle limit and delta_c to an authority limit; below
//! `min_speed_m_s` the AFS is off (eq 24 is singular at V_x = 0) and it fades in linearly up to
//! twice that speed. V_y is the observer estimate (or 0, see `VySource`). The rate limit is
//! applied downstream by the road-wheel command filter (`fw_smc::CommandFilter`).

use crate::config::{AfsConfig, VehicleCalibration};
use crate::util::{clamp_abs, sat};

/// The AFS controller (stateless: the law is algebraic in its inputs).
#[derive(Debug, Clone, Copy)]
pub struct Afs {
    lf_cf: f64,
    lr_cr: f64,
    lf2_cf: f64,
    lr2_cr: f64,
    yaw_inertia: f64,
    lambda_1: f64,
    beta_1: f64,
    phi_1: f64,
    max_correction: f64,
    authority: f64,
    min_speed: f64,
}

/// Inputs of one AFS evaluation.
#[derive(Debug, Clone, Copy, Default)]
pub struct AfsInput {
    /// Measured yaw rate gamma [rad/s].
    pub yaw_rate_rad_s: f64,
    /// Reference gamma_d [rad/s].
    pub yaw_rate_ref_rad_s: f64,
    /// gamma_d' [rad/s^2].
    pub yaw_accel_ref_rad_s2: f64,
    /// Lateral velocity used in the law [m/s].
    pub lateral_velocity_m_s: f64,
    /// Longitudinal speed [m/s].
    pub speed_m_s: f64,
    /// Driver's road-wheel angle delta_f = SW / OSR \[rad\].
    pub driver_angle_rad: f64,
    /// Road-wheel angle limit \[rad\].
    pub angle_limit_rad: f64,
}

/// Output of one AFS evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AfsOutput {
    /// Total road-wheel command delta = delta_f + delta_c \[rad\] (limited).
    pub road_wheel_angle_rad: f64,
    /// Correction delta_c \[rad\] (limited).
    pub correction_rad: f64,
    /// Sliding variable S = gamma - gamma_d [rad/s].
    pub surface_rad_s: f64,
    /// Fade-in weight of the AFS at this speed [0, 1].
    pub weight: f64,
    /// True if an angle or authority limit cut the law's output.
    pub limited: bool,
}

impl Afs {
    /// From the nominal vehicle and the AFS gains.
    pub fn new(v: &VehicleCalibration, c: &AfsConfig) -> Self {
        let (lf, lr) = (v.cg_to_front_axle_m, v.cg_to_rear_axle_m);
        let (cf, cr) = (
            v.front_cornering_stiffness_n_rad,
            v.rear_cornering_stiffness_n_rad,
        );
        Self {
            lf_cf: lf * cf,
            lr_cr: lr * cr,
            lf2_cf: lf * lf * cf,
            lr2_cr: lr * lr * cr,
            yaw_inertia: v.yaw_inertia_kg_m2,
            lambda_1: c.lambda_1_s,
            beta_1: c.beta_1_rad_s2,
            phi_1: c.phi_1_rad_s,
            max_correction: c.max_correction_rad,
            authority: 1.0,
            min_speed: c.min_speed_m_s,
        }
    }

    /// a21, a22 of eq 55 [1/(m s), 1/s] and b = l_f C_f / I_zz [1/s^2] at `speed_m_s`.
    pub fn coefficients(&self, speed_m_s: f64) -> (f64, f64, f64) {
        let v = speed_m_s.abs().max(self.min_speed);
        let a21 = -(self.lf_cf - self.lr_cr) / (self.yaw_inertia * v);
        let a22 = -(self.lf2_cf + self.lr2_cr) / (self.yaw_inertia * v);
        (a21, a22, self.lf_cf / self.yaw_inertia)
    }

    /// Boundary-layer thickness phi_1 [rad/s].
    pub fn boundary_layer_rad_s(&self) -> f64 {
        self.phi_1
    }

    /// Scales the authority limit on |delta_c| to `fraction` x `max_correction_rad`
    /// (clamped to [0, 1]; 1, the default, is the full limit). Degraded redundant operation
    /// uses it to halve the correction authority.
    pub fn set_authority(&mut self, fraction: f64) {
        self.authority = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }

    /// The authority fraction in force.
    pub fn authority(&self) -> f64 {
        self.authority
    }

    /// Evaluates eq 61 (with eq 62) and the limits.
    pub fn evaluate(&self, i: &AfsInput) -> AfsOutput {
        let s = i.yaw_rate_rad_s - i.yaw_rate_ref_rad_s;
        let (a21, a22, b) = self.coefficients(i.speed_m_s);
        let delta_law = -(a21 * i.lateral_velocity_m_s + a22 * i.yaw_rate_rad_s
            - i.yaw_accel_ref_rad_s2
            + self.lambda_1 * s
            + self.beta_1 * sat(s / self.phi_1))
            / b;
        let v = i.speed_m_s.abs();
        let weight = ((v - self.min_speed) / self.min_speed).clamp(0.0, 1.0);
        let raw_correction = weight * (delta_law - i.driver_angle_rad);
        let mut correction = clamp_abs(raw_correction, self.max_correction * self.authority);
        let total = clamp_abs(i.driver_angle_rad + correction, i.angle_limit_rad);
        if total.is_finite() && i.driver_angle_rad.is_finite() {
            correction = total - clamp_abs(i.driver_angle_rad, i.angle_limit_rad);
        }
        let limited = correction != raw_correction;
        AfsOutput {
            road_wheel_angle_rad: total,
            correction_rad: correction,
            surface_rad_s: s,
            weight,
            limited,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn input(gamma: f64, gamma_d: f64, vy: f64) -> AfsInput {
        AfsInput {
            yaw_rate_rad_s: gamma,
            yaw_rate_ref_rad_s: gamma_d,
            yaw_accel_ref_rad_s2: 0.05,
            lateral_velocity_m_s: vy,
            speed_m_s: 27.78,
            driver_angle_rad: 0.01,
            angle_limit_rad: 0.61,
        }
    }

    /// Substituting the law back into the nominal model (eq 59) must give the reaching law
    /// S' = -lambda_1 S - beta_1 sat(S/phi_1) exactly (eq 66): the Lyapunov derivative
    /// V' = S S' is negative, and <= -beta_1 |S| outside the boundary layer.
    #[test]
    fn law_imposes_the_reaching_law_on_the_nominal_model() {
        let v = VehicleCalibration::default();
        let c = AfsConfig {
            max_correction_rad: 1.0,
            ..Default::default()
        };
        let afs = Afs::new(&v, &c);
        for &(g, gd, vy) in &[
            (0.1, 0.05, 0.3),
            (-0.2, 0.0, -0.5),
            (0.051, 0.05, 0.0),
            (0.0, 0.3, 1.0),
        ] {
            let i = input(g, gd, vy);
            let o = afs.evaluate(&i);
            let (a21, a22, b) = afs.coefficients(i.speed_m_s);
            let s_dot = a21 * vy + a22 * g + b * o.road_wheel_angle_rad - i.yaw_accel_ref_rad_s2;
            let s = g - gd;
            let expected =
                -c.lambda_1_s * s - c.beta_1_rad_s2 * (s / c.phi_1_rad_s).clamp(-1.0, 1.0);
            assert_relative_eq!(s_dot, expected, epsilon = 1e-9);
            assert!(s * s_dot < 0.0);
            if s.abs() > c.phi_1_rad_s {
                assert!(s * s_dot <= -c.beta_1_rad_s2 * s.abs() + 1e-12);
            }
            assert_relative_eq!(
                o.correction_rad,
                o.road_wheel_angle_rad - i.driver_angle_rad,
                epsilon = 1e-15
            );
        }
    }

    #[test]
    fn limits_and_low_speed_fade() {
        let afs = Afs::new(&VehicleCalibration::default(), &AfsConfig::default());
        // A huge error asks for more than the authority limit.
        let o = afs.evaluate(&input(0.0, 2.0, 0.0));
        assert!(o.limited);
        assert_relative_eq!(o.correction_rad, 0.15, epsilon = 1e-15);
        // Standing still: no correction at all.
        let o = afs.evaluate(&AfsInput {
            speed_m_s: 1.0,
            ..input(0.5, 0.0, 0.0)
        });
        assert_eq!((o.weight, o.correction_rad), (0.0, 0.0));
        // Non-finite inputs never produce a non-finite command.
        let o = afs.evaluate(&AfsInput {
            yaw_rate_rad_s: f64::NAN,
            ..input(0.0, 0.0, 0.0)
        });
        assert!(o.road_wheel_angle_rad.is_finite());
    }
}
