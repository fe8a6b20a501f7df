//! Reference generation: the desired yaw rate (eq 63-64) and the steering-feel reference model
//! (eq 69-70).
//!
//! * [`YawReference`]: gamma_d = V_x delta_f / (l + K_u V_x^2), bounded by the friction limit
//!   |gamma_d| <= 0.85 mu g / V_x (docs/physics.md A3). Its derivative is taken analytically from
//!   delta_f's rate (the chain rule at constant speed), so no numerical differentiation of a
//!   noisy signal is ever done; on the bound the derivative is 0.
//! * [`SteerFeelModel`]: J_s d2(delta_sd) + B_s d(delta_sd) + K_s delta_sd = K_bd T_d - k_a T_a,
//!   the mechanical steering the driver should feel (docs/physics.md S7), T_a the measured aligning
//!   torque. Being linear with a held input, it is discretised exactly (zero-order hold via the
//!   matrix exponential), so it matches its analytic response to round-off at any step size.
//! * [`DriverTorqueEstimator`]: the ECU measures the column (torsion-bar) torque T_col below the
//!   wheel, not T_d. The wheel's own equation (eq 25) gives T_d = T_col + J_sw theta'' +
//!   B_sw theta' exactly; theta' is the SW-rate sensor and theta'' its low-passed difference.
//!   Using T_col alone would make the driver feel J_s + J_sw and B_s + B_sw (the wheel counted
//!   twice). Driving the model with T_col in an equivalent "column form" (J_s - J_sw) was tried
//!   and rejected: its tiny inertia closes a fast loop through the motor and goes unstable.

use crate::config::{ReferenceConfig, VehicleCalibration};
use crate::util::expm;

/// Yaw-rate reference of eq 63-64 with the friction bound.
#[derive(Debug, Clone, Copy)]
pub struct YawReference {
    wheelbase_m: f64,
    understeer_rad_s2_m: f64,
    bound_accel_m_s2: f64,
}

/// One evaluation of [`YawReference`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct YawRef {
    /// gamma_d [rad/s].
    pub yaw_rate_rad_s: f64,
    /// d(gamma_d)/dt [rad/s^2].
    pub yaw_accel_rad_s2: f64,
    /// True if the friction bound is active.
    pub bounded: bool,
}

impl YawReference {
    /// From the nominal vehicle.
    pub fn new(v: &VehicleCalibration) -> Self {
        let l = v.cg_to_front_axle_m + v.cg_to_rear_axle_m;
        let (cf, cr) = (
            v.front_cornering_stiffness_n_rad,
            v.rear_cornering_stiffness_n_rad,
        );
        // eq 64 [rad s^2/m] (docs/physics.md A5)
        let ku = v.mass_kg * (v.cg_to_rear_axle_m * cr - v.cg_to_front_axle_m * cf) / (l * cf * cr);
        Self {
            wheelbase_m: l,
            understeer_rad_s2_m: ku,
            bound_accel_m_s2: v.friction_bound_factor * v.road_friction * v.gravity_m_s2,
        }
    }

    /// Understeer gradient K_u [rad s^2/m].
    pub fn understeer_rad_s2_m(&self) -> f64 {
        self.understeer_rad_s2_m
    }

    /// gamma_d and its derivative from the driver's road-wheel angle delta_f \[rad\], its rate
    /// [rad/s] and the speed [m/s] (speed assumed constant over a step, as eq 24 does).
    pub fn evaluate(&self, delta_f_rad: f64, delta_f_rate_rad_s: f64, speed_m_s: f64) -> YawRef {
        let v = speed_m_s.abs();
        let gain = v / (self.wheelbase_m + self.understeer_rad_s2_m * v * v);
        let gamma = gain * delta_f_rad;
        let rate = gain * delta_f_rate_rad_s;
        // The bound is a_y/V; below 1 m/s it would allow absurd yaw rates, so V >= 1 there.
        let bound = self.bound_accel_m_s2 / v.max(1.0);
        if gamma.abs() > bound {
            YawRef {
                yaw_rate_rad_s: bound.copysign(gamma),
                yaw_accel_rad_s2: 0.0,
                bounded: true,
            }
        } else {
            YawRef {
                yaw_rate_rad_s: gamma,
                yaw_accel_rad_s2: rate,
                bounded: false,
            }
        }
    }
}

/// The steering-feel reference model eq 69, exactly discretised.
#[derive(Debug, Clone, Copy)]
pub struct SteerFeelModel {
    inertia: f64,
    damping: f64,
    stiffness: f64,
    torsion_bar_ratio: f64,
    aligning_scale: f64,
    angle_limit_rad: f64,
    /// Transition matrix and input vector for the current period.
    phi: [[f64; 2]; 2],
    gamma: [f64; 2],
    period_s: f64,
    angle_rad: f64,
    rate_rad_s: f64,
    driver_torque_nm: f64,
}

impl SteerFeelModel {
    /// From the configuration; discretised for `period_s`.
    pub fn new(c: &ReferenceConfig, period_s: f64) -> Self {
        let mut m = Self {
            inertia: c.inertia_kg_m2,
            damping: c.damping_nm_s_rad,
            stiffness: c.stiffness_nm_rad,
            torsion_bar_ratio: c.torsion_bar_ratio,
            aligning_scale: c.aligning_torque_scale,
            angle_limit_rad: c.angle_limit_rad,
            phi: [[1.0, 0.0], [0.0, 1.0]],
            gamma: [0.0, 0.0],
            period_s: 0.0,
            angle_rad: 0.0,
            rate_rad_s: 0.0,
            driver_torque_nm: 0.0,
        };
        m.discretise(period_s);
        m
    }

    /// Recomputes the ZOH matrices for a new period (no-op if unchanged).
    pub fn discretise(&mut self, period_s: f64) {
        if period_s == self.period_s || !(period_s > 0.0 && period_s.is_finite()) {
            return;
        }
        // Augmented [[A, B], [0, 0]] h: its exponential holds Phi and Gamma.
        let h = period_s;
        let aug = [
            [0.0, h, 0.0],
            [
                -self.stiffness / self.inertia * h,
                -self.damping / self.inertia * h,
                h / self.inertia,
            ],
            [0.0, 0.0, 0.0],
        ];
        let e = expm(&aug);
        self.phi = [[e[0][0], e[0][1]], [e[1][0], e[1][1]]];
        self.gamma = [e[0][2], e[1][2]];
        self.period_s = period_s;
    }

    /// Advances one period with the driver torque and aligning torque held over it; returns
    /// (delta_sd \[rad\], its rate [rad/s]).
    pub fn step(&mut self, driver_torque_nm: f64, aligning_torque_nm: f64) -> (f64, f64) {
        let u =
            self.torsion_bar_ratio * driver_torque_nm - self.aligning_scale * aligning_torque_nm;
        if !u.is_finite() {
            return (self.angle_rad, self.rate_rad_s);
        }
        let (x, v) = (self.angle_rad, self.rate_rad_s);
        let mut nx = self.phi[0][0] * x + self.phi[0][1] * v + self.gamma[0] * u;
        let mut nv = self.phi[1][0] * x + self.phi[1][1] * v + self.gamma[1] * u;
        // Steering lock: an end stop, the rate into it is absorbed.
        if nx.abs() > self.angle_limit_rad {
            nx = self.angle_limit_rad.copysign(nx);
            if nv * nx > 0.0 {
                nv = 0.0;
            }
        }
        self.angle_rad = nx;
        self.rate_rad_s = nv;
        self.driver_torque_nm = driver_torque_nm;
        (nx, nv)
    }

    /// Re-synchronises the model to the measured wheel (bumpless restart of the feel loop).
    pub fn resync(&mut self, angle_rad: f64, rate_rad_s: f64) {
        if angle_rad.is_finite() {
            self.angle_rad = angle_rad.clamp(-self.angle_limit_rad, self.angle_limit_rad);
        }
        self.rate_rad_s = if rate_rad_s.is_finite() {
            rate_rad_s
        } else {
            0.0
        };
    }

    /// Column torque the steering-wheel motor must add to the passive system's inertia and
    /// damping (J_s, B_s with the shorted motor) for the wheel to move like the model:
    /// (1 - K_bd) T_d + K_s delta_sd + k_a T_a [N m], T_d as given in the last step.
    pub fn holding_torque_nm(&self, aligning_torque_nm: f64) -> f64 {
        (1.0 - self.torsion_bar_ratio) * self.driver_torque_nm
            + self.stiffness * self.angle_rad
            + self.aligning_scale * aligning_torque_nm
    }

    /// delta_sd \[rad\].
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// d(delta_sd)/dt [rad/s].
    pub fn rate_rad_s(&self) -> f64 {
        self.rate_rad_s
    }
}

/// Reconstructs the driver torque from the column torque and the SW-rate sensor (eq 25).
#[derive(Debug, Clone, Copy)]
pub struct DriverTorqueEstimator {
    wheel_inertia: f64,
    wheel_damping: f64,
    accel: crate::util::LowPass,
    prev_rate: Option<f64>,
}

impl DriverTorqueEstimator {
    /// From the wheel's J_sw and B_sw and the time constant of the acceleration low-pass.
    pub fn new(c: &ReferenceConfig) -> Self {
        Self {
            wheel_inertia: c.wheel_inertia_kg_m2,
            wheel_damping: c.wheel_damping_nm_s_rad,
            accel: crate::util::LowPass::new(c.accel_filter_tau_s),
            prev_rate: None,
        }
    }

    /// T_d estimate [N m]; without a valid rate, T_col alone.
    pub fn estimate(
        &mut self,
        column_torque_nm: f64,
        sw_rate_rad_s: Option<f64>,
        dt_s: f64,
    ) -> f64 {
        match sw_rate_rad_s {
            Some(w) if w.is_finite() => {
                let a = self.prev_rate.map_or(0.0, |p| (w - p) / dt_s);
                self.prev_rate = Some(w);
                let a = self.accel.step(a, dt_s);
                column_torque_nm + self.wheel_inertia * a + self.wheel_damping * w
            }
            _ => {
                self.prev_rate = None;
                self.accel.clear();
                column_torque_nm
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// docs/physics.md section 2: unladen, 30 km/h, 125 deg SW -> r_ss = 22.13 deg/s; 100 km/h yaw
    /// gain r/delta = 8.825 1/s; the friction limit mu g / V at 100 km/h is 18.2 deg/s, of which
    /// 85 % (15.47 deg/s) is allowed.
    #[test]
    fn yaw_reference_matches_the_analytic_bicycle_numbers() {
        let yr = YawReference::new(&VehicleCalibration::default());
        assert_relative_eq!(yr.understeer_rad_s2_m(), 6.2924e-4, max_relative = 1e-4);
        let d = 125f64.to_radians() / 17.4;
        let r = yr.evaluate(d, 0.0, 30.0 / 3.6);
        assert!(!r.bounded);
        assert_relative_eq!(r.yaw_rate_rad_s.to_degrees(), 22.13, max_relative = 1e-3);
        let r = yr.evaluate(0.01, 0.02, 100.0 / 3.6);
        assert_relative_eq!(r.yaw_rate_rad_s, 0.08825, max_relative = 1e-3);
        assert_relative_eq!(r.yaw_accel_rad_s2, 2.0 * 0.08825, max_relative = 1e-3);
        let r = yr.evaluate(-0.1, 1.0, 100.0 / 3.6);
        assert!(r.bounded);
        assert_relative_eq!(
            r.yaw_rate_rad_s.to_degrees(),
            -0.85 * 18.2,
            max_relative = 2e-3
        );
        assert_eq!(r.yaw_accel_rad_s2, 0.0);
    }

    /// The analytic derivative equals the finite difference of gamma_d for a smooth input.
    #[test]
    fn yaw_reference_derivative_is_consistent_with_gamma_d() {
        let yr = YawReference::new(&VehicleCalibration::default());
        let v = 27.0;
        let df = |t: f64| 0.02 * (3.0 * t).sin();
        let dfr = |t: f64| 0.06 * (3.0 * t).cos();
        for i in 0..20 {
            let t = 0.1 * i as f64;
            let h = 1e-6;
            let fd = (yr.evaluate(df(t + h), 0.0, v).yaw_rate_rad_s
                - yr.evaluate(df(t - h), 0.0, v).yaw_rate_rad_s)
                / (2.0 * h);
            assert_relative_eq!(
                yr.evaluate(df(t), dfr(t), v).yaw_accel_rad_s2,
                fd,
                epsilon = 1e-7
            );
        }
    }

    /// Step torque T on J x'' + B x' + K x = T: underdamped closed form, and the K = 0 ramp.
    #[test]
    fn feel_model_matches_its_analytic_step_response() {
        let c = ReferenceConfig {
            stiffness_nm_rad: 4.0,
            ..Default::default()
        };
        let (j, b, k) = (c.inertia_kg_m2, c.damping_nm_s_rad, c.stiffness_nm_rad);
        let mut m = SteerFeelModel::new(&c, 1e-3);
        let t_nm = 0.8;
        let wn = (k / j).sqrt();
        let zeta = b / (2.0 * (k * j).sqrt());
        assert!(zeta < 1.0);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        for i in 1..=2000 {
            let (x, v) = m.step(t_nm, 0.0);
            let t = i as f64 * 1e-3;
            let e = (-zeta * wn * t).exp();
            let xa = t_nm / k * (1.0 - e * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin()));
            let va = t_nm / k * e * (wn * wn / wd) * (wd * t).sin();
            assert_relative_eq!(x, xa, epsilon = 1e-10);
            assert_relative_eq!(v, va, epsilon = 1e-9);
        }
        // K = 0: x = (T/B)(t - (J/B)(1 - exp(-B t / J))); the aligning torque enters as -k_a T_a.
        let c0 = ReferenceConfig {
            stiffness_nm_rad: 0.0,
            ..Default::default()
        };
        let mut m = SteerFeelModel::new(&c0, 1e-3);
        let ta = -20.0; // -k_a T_a = +0.4 N m
        let u = -c0.aligning_torque_scale * ta;
        let (j, b) = (c0.inertia_kg_m2, c0.damping_nm_s_rad);
        for i in 1..=500 {
            let (x, _) = m.step(0.0, ta);
            let t = i as f64 * 1e-3;
            let xa = u / b * (t - j / b * (1.0 - (-b * t / j).exp()));
            assert_relative_eq!(x, xa, epsilon = 1e-10);
        }
    }

    #[test]
    fn feel_model_stops_at_the_lock_and_ignores_non_finite_input() {
        let mut m = SteerFeelModel::new(&ReferenceConfig::default(), 1e-3);
        for _ in 0..20_000 {
            m.step(30.0, 0.0);
        }
        assert_eq!(m.angle_rad(), 10.6);
        let before = (m.angle_rad(), m.rate_rad_s());
        assert_eq!(m.step(f64::NAN, 0.0), before);
    }
}
