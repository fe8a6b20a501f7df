//! Lateral-velocity observer: V_y is not a sensor, the AFS law (eq 61) needs it.
//!
//! A Luenberger observer on the nominal 2-DOF model (eq 24), x = [V_y, gamma], input = the
//! measured road-wheel angle delta, parameter = measured speed V, outputs y = [gamma, a_y] with
//! a_y = c1 V_y + c2 gamma + d delta (c1 = -(C_f+C_r)/(mV), c2 = -(l_f C_f - l_r C_r)/(mV),
//! d = C_f/m). The gain is chosen with the structure
//!
//! L = [[a12 - k c2, k], [l_gamma, 0]],
//!
//! which makes the error dynamics triangular with poles (1-k) c1 and a22 - l_gamma, both
//! stable for 0 <= k < 1 at any speed. Substituting L, the V_y equation becomes
//!
//! V_y' = (1-k) a_y_model(V_y, gamma_m, delta) + k a_y_m - V gamma_m,
//!
//! i.e. a blend of the kinematic identity V_y' = a_y - V gamma (exact for planar motion, no
//! tyre model, but it integrates sensor bias) and the tyre model (drift-free but depends on the
//! nominal mass and cornering stiffness). k = 0.8 lets kinematics dominate transients while
//! the model removes drift with time constant 1/((1-k)|c1|). It is integrated semi-implicitly
//! (the stiff c1 term implicit), so it is stable at any step. Below `min_speed_m_s` the model is
//! meaningless and the estimate is held at 0.

use crate::config::{ObserverConfig, VehicleCalibration};

/// The V_y observer.
#[derive(Debug, Clone, Copy)]
pub struct LateralVelocityObserver {
    mass: f64,
    yaw_inertia: f64,
    lf: f64,
    lr: f64,
    cf: f64,
    cr: f64,
    k: f64,
    l_gamma: f64,
    min_speed: f64,
    vy_m_s: f64,
    yaw_rate_rad_s: f64,
}

impl LateralVelocityObserver {
    /// From the nominal vehicle.
    pub fn new(v: &VehicleCalibration, c: &ObserverConfig) -> Self {
        Self {
            mass: v.mass_kg,
            yaw_inertia: v.yaw_inertia_kg_m2,
            lf: v.cg_to_front_axle_m,
            lr: v.cg_to_rear_axle_m,
            cf: v.front_cornering_stiffness_n_rad,
            cr: v.rear_cornering_stiffness_n_rad,
            k: c.accel_weight,
            l_gamma: c.yaw_gain_s,
            min_speed: c.min_speed_m_s,
            vy_m_s: 0.0,
            yaw_rate_rad_s: 0.0,
        }
    }

    /// Advances one step of `dt_s` with the measurements; returns the V_y estimate [m/s].
    pub fn step(
        &mut self,
        road_wheel_angle_rad: f64,
        speed_m_s: f64,
        yaw_rate_rad_s: f64,
        lateral_accel_m_s2: f64,
        dt_s: f64,
    ) -> f64 {
        let inputs_ok = road_wheel_angle_rad.is_finite()
            && speed_m_s.is_finite()
            && yaw_rate_rad_s.is_finite()
            && lateral_accel_m_s2.is_finite()
            && dt_s > 0.0;
        if !inputs_ok || speed_m_s.abs() < self.min_speed {
            self.reset(if yaw_rate_rad_s.is_finite() {
                yaw_rate_rad_s
            } else {
                0.0
            });
            return self.vy_m_s;
        }
        let v = speed_m_s.abs();
        let m = self.mass;
        let c1 = -(self.cf + self.cr) / (m * v);
        let c2 = -(self.lf * self.cf - self.lr * self.cr) / (m * v);
        let d = self.cf / m;
        let k = self.k;
        // V_y' = (1-k)(c1 V_y + c2 g + d delta) + k a_y - V g, c1 term implicit.
        let explicit = (1.0 - k) * (c2 * yaw_rate_rad_s + d * road_wheel_angle_rad)
            + k * lateral_accel_m_s2
            - v * yaw_rate_rad_s;
        self.vy_m_s = (self.vy_m_s + dt_s * explicit) / (1.0 - dt_s * (1.0 - k) * c1);
        // gamma_hat' = a21 V_y + a22 gamma_hat + b delta + l_gamma (gamma_m - gamma_hat), a22 and
        // l_gamma implicit. Its innovation is a model-consistency measure (not used for control).
        let a21 = -(self.lf * self.cf - self.lr * self.cr) / (self.yaw_inertia * v);
        let a22 =
            -(self.lf * self.lf * self.cf + self.lr * self.lr * self.cr) / (self.yaw_inertia * v);
        let b = self.lf * self.cf / self.yaw_inertia;
        let g_explicit =
            a21 * self.vy_m_s + b * road_wheel_angle_rad + self.l_gamma * yaw_rate_rad_s;
        self.yaw_rate_rad_s =
            (self.yaw_rate_rad_s + dt_s * g_explicit) / (1.0 - dt_s * (a22 - self.l_gamma));
        self.vy_m_s
    }

    /// Restarts at V_y = 0 and the given yaw rate.
    pub fn reset(&mut self, yaw_rate_rad_s: f64) {
        self.vy_m_s = 0.0;
        self.yaw_rate_rad_s = yaw_rate_rad_s;
    }

    /// Current V_y estimate [m/s].
    pub fn lateral_velocity_m_s(&self) -> f64 {
        self.vy_m_s
    }

    /// Current filtered yaw-rate estimate [rad/s].
    pub fn yaw_rate_rad_s(&self) -> f64 {
        self.yaw_rate_rad_s
    }
}

/// Cross-check of the yaw-rate sensor against the nominal bicycle driven open-loop by the
/// measured road-wheel angle and speed. Range and rate checks cannot see a stuck, drifting or
/// biased gyro; this one flags the yaw rate when |gamma_m - gamma_model| exceeds a threshold for
/// a number of consecutive cycles. The threshold must cover the laden/nominal yaw-gain
/// difference (+2.7 % at 100 km/h with the same tyres, docs/model.md "Tyres"; chosen when a
/// refitted laden tyre gave +14 %) and tyre saturation: 0.15 rad/s.
#[derive(Debug, Clone, Copy)]
pub struct YawCrossCheck {
    model: LateralVelocityObserver,
    vy_m_s: f64,
    yaw_rate_rad_s: f64,
    threshold_rad_s: f64,
    cycles: u32,
    count: u32,
    primed: bool,
}

impl YawCrossCheck {
    /// From the nominal vehicle and the observer settings.
    pub fn new(v: &VehicleCalibration, c: &ObserverConfig) -> Self {
        Self {
            model: LateralVelocityObserver::new(v, c),
            vy_m_s: 0.0,
            yaw_rate_rad_s: 0.0,
            threshold_rad_s: c.yaw_mismatch_rad_s,
            cycles: c.yaw_mismatch_cycles,
            count: 0,
            primed: false,
        }
    }

    /// Advances the model; returns true while the mismatch is confirmed. `yaw_rate_rad_s` is
    /// None when the sensor is already known bad (the model keeps running, no verdict).
    pub fn step(
        &mut self,
        road_wheel_angle_rad: f64,
        speed_m_s: f64,
        yaw_rate_rad_s: Option<f64>,
        dt_s: f64,
    ) -> bool {
        let m = &self.model;
        let v = speed_m_s.abs();
        if !(road_wheel_angle_rad.is_finite() && v.is_finite() && v >= m.min_speed && dt_s > 0.0) {
            // No model below the minimum speed: restart from the sensor (or rest) later.
            self.primed = false;
            self.count = 0;
            return false;
        }
        if !self.primed {
            self.vy_m_s = 0.0;
            self.yaw_rate_rad_s = yaw_rate_rad_s.unwrap_or(0.0);
            self.primed = true;
        }
        // eq 24 with the nominal parameters, semi-implicit (diagonal terms implicit).
        let (mass, iz, lf, lr, cf, cr) = (m.mass, m.yaw_inertia, m.lf, m.lr, m.cf, m.cr);
        let a11 = -(cf + cr) / (mass * v);
        let a12 = -(lf * cf - lr * cr) / (mass * v) - v;
        let a21 = -(lf * cf - lr * cr) / (iz * v);
        let a22 = -(lf * lf * cf + lr * lr * cr) / (iz * v);
        let (b1, b2) = (cf / mass, lf * cf / iz);
        let d = road_wheel_angle_rad;
        let vy = (self.vy_m_s + dt_s * (a12 * self.yaw_rate_rad_s + b1 * d)) / (1.0 - dt_s * a11);
        let r = (self.yaw_rate_rad_s + dt_s * (a21 * vy + b2 * d)) / (1.0 - dt_s * a22);
        self.vy_m_s = vy;
        self.yaw_rate_rad_s = r;
        match yaw_rate_rad_s {
            Some(g) if (g - r).abs() > self.threshold_rad_s => {
                self.count = self.count.saturating_add(1)
            }
            Some(_) => self.count = 0,
            None => {}
        }
        self.count >= self.cycles
    }

    /// The model's yaw rate [rad/s].
    pub fn model_yaw_rate_rad_s(&self) -> f64 {
        self.yaw_rate_rad_s
    }

    /// Re-anchors the model's yaw-rate state (the redundant channels' cross-check sets it to
    /// the agreed yaw rate of both gyros, so the model only runs free during a disagreement).
    pub fn set_model_yaw_rate(&mut self, yaw_rate_rad_s: f64) {
        if yaw_rate_rad_s.is_finite() {
            self.yaw_rate_rad_s = yaw_rate_rad_s;
            self.primed = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Linear bicycle with given parameters (independent of the observer code), RK4.
    fn bicycle(p: (f64, f64, f64, f64), v: f64, x: [f64; 2], delta: f64) -> ([f64; 2], f64) {
        let (m, iz, lf, lr) = p;
        let c = 165_000.0;
        let f = |x: [f64; 2]| {
            let fyf = -c * ((x[0] + lf * x[1]) / v - delta);
            let fyr = -c * ((x[0] - lr * x[1]) / v);
            (
                [(fyf + fyr) / m - v * x[1], (lf * fyf - lr * fyr) / iz],
                (fyf + fyr) / m,
            )
        };
        let h = 1e-3;
        let (k1, ay) = f(x);
        let (k2, _) = f([x[0] + h / 2.0 * k1[0], x[1] + h / 2.0 * k1[1]]);
        let (k3, _) = f([x[0] + h / 2.0 * k2[0], x[1] + h / 2.0 * k2[1]]);
        let (k4, _) = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
        (
            [
                x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            ],
            ay,
        )
    }

    /// A gyro frozen at its onset value in a lane change is caught by the cross-check (a range
    /// or rate check cannot), while the healthy laden car at 0.4 g never trips it.
    #[test]
    fn yaw_cross_check_catches_a_stuck_gyro_but_not_the_laden_car() {
        let run = |p: (f64, f64, f64, f64), stuck_from: Option<usize>| -> Option<usize> {
            let c = ObserverConfig::default();
            let mut chk = YawCrossCheck::new(&VehicleCalibration::default(), &c);
            let v = 100.0 / 3.6;
            let mut x = [0.0, 0.0];
            let mut frozen = 0.0;
            for k in 0..4000 {
                let t = k as f64 * 1e-3;
                let delta = if t < 2.0 {
                    0.022 * (std::f64::consts::PI * t).sin()
                } else {
                    0.0
                };
                let mut gyro = x[1];
                match stuck_from {
                    Some(s) if k == s => frozen = gyro,
                    _ => {}
                }
                if stuck_from.is_some_and(|s| k >= s) {
                    gyro = frozen;
                }
                if chk.step(delta, v, Some(gyro), 1e-3) {
                    return Some(k);
                }
                x = bicycle(p, v, x, delta).0;
            }
            None
        };
        assert_eq!(run((1600.0, 1991.0, 1.315, 1.347), None), None);
        assert_eq!(run((1300.0, 1808.8, 1.2247, 1.4373), None), None);
        // Frozen at 0.25 s (0.14 rad/s, rising): the true yaw crosses zero near 1.0 s, so the
        // error exceeds 0.15 rad/s from about 1.05 s and is confirmed 100 cycles later.
        let k = run((1600.0, 1991.0, 1.315, 1.347), Some(250)).expect("stuck gyro not detected");
        assert!(k < 1300, "detected only at cycle {k}");
    }

    fn run(p: (f64, f64, f64, f64)) -> f64 {
        let mut o = LateralVelocityObserver::new(
            &VehicleCalibration::default(),
            &ObserverConfig::default(),
        );
        let v = 100.0 / 3.6;
        let mut x = [0.0, 0.0];
        let mut worst: f64 = 0.0;
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            let delta = if t < 2.0 {
                0.022 * (std::f64::consts::PI * t).sin()
            } else {
                0.0
            };
            let (nx, ay) = bicycle(p, v, x, delta);
            let est = o.step(delta, v, x[1], ay, 1e-3);
            worst = worst.max((est - x[0]).abs());
            x = nx;
        }
        worst
    }

    /// On the nominal (unladen) car the estimate is near exact; on the laden car (mass +23 %,
    /// weight shifted rearwards) it stays within 0.15 m/s over a 0.4 g lane change.
    #[test]
    fn observer_tracks_true_lateral_velocity_on_nominal_and_laden_bicycles() {
        let nominal = run((1300.0, 1808.8, 1.2247, 1.4373));
        let laden = run((1600.0, 1991.0, 1.315, 1.347));
        assert!(nominal < 0.01, "nominal error {nominal}");
        assert!(laden < 0.15, "laden error {laden}");
    }
}
