//! Vehicle metrics of a run (the `metrics` object of summary.json), computed from the
//! recorded rows, so the same numbers come out of a live run, a re-read run directory and a
//! campaign.
//!
//! Definitions (over every recorded cycle, k = 0..n-1):
//! - yaw-rate error e_k = `yaw_rate` - `yaw_rate_ref` (true yaw rate minus the ECU's
//!   reference gamma_d); `rms_yaw_rate_error` = sqrt(mean e_k^2), `max_abs_yaw_rate_error`
//!   = max |e_k| [rad/s]. In modes without a reference (conventional, open loop) the ECU
//!   publishes its reference anyway or 0; the error is then the yaw rate itself.
//! - `max_lateral_deviation_m`: max over k of |y_k - y_ref(x_k)|, where y_ref is the
//!   driver's desired path (linear interpolation in x, held constant beyond its ends) when
//!   the driver follows one, else y_ref = 0 (the straight line the car started on). It is
//!   the offset in global y, not the perpendicular distance: for a lane change (path slope
//!   below 0.1) the two differ by less than 0.5 %.
//! - `max_abs_ay` [m/s^2], `max_sw_motor_torque_nm`, `max_fw_motor_torque_nm`: max |.|.
//! - extras: `*_at_3s` (the paper quotes yaw rate, ay and distance at 3 s), `distance_m`
//!   (path length of the CG), tracking errors of the steering-wheel and road-wheel angles.
//!
//! A non-finite sample makes the metrics that see it NaN (written as `null`), so a broken run
//! can never pass a criterion. An empty run gives NaN everywhere.

use crate::rows::SignalRow;
use serde::Serialize;

/// Simulated time of the paper's quoted values [s].
pub const PAPER_QUOTE_TIME_S: f64 = 3.0;

/// The metrics of one run. Field names are the summary.json keys.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// RMS of yaw_rate - yaw_rate_ref [rad/s].
    pub rms_yaw_rate_error: f64,
    /// Max |yaw_rate - yaw_rate_ref| [rad/s].
    pub max_abs_yaw_rate_error: f64,
    /// Max |ay| [m/s^2].
    pub max_abs_ay: f64,
    /// Max lateral offset from the reference path (or from y = 0) [m].
    pub max_lateral_deviation_m: f64,
    /// Max |steering-wheel motor torque| [N m].
    pub max_sw_motor_torque_nm: f64,
    /// Max |front-wheel motor torque| [N m].
    pub max_fw_motor_torque_nm: f64,
    /// What `max_lateral_deviation_m` is measured against: `driver_path` or `y=0`.
    pub lateral_deviation_reference: String,
    /// Max |yaw rate| [rad/s].
    pub max_abs_yaw_rate_rad_s: f64,
    /// Max |roll| [rad].
    pub max_abs_roll_rad: f64,
    /// Max |steer_wheel_angle - steer_wheel_angle_ref| [rad].
    pub max_abs_steer_wheel_angle_error_rad: f64,
    /// Max |road_wheel_angle - road_wheel_angle_ref| [rad].
    pub max_abs_road_wheel_angle_error_rad: f64,
    /// Max |AFS correction| [rad].
    pub max_abs_afs_correction_rad: f64,
    /// Max |driver torque| [N m].
    pub max_abs_driver_torque_nm: f64,
    /// Path length of the CG over the run [m].
    pub distance_m: f64,
    /// Yaw rate at t = 3 s [rad/s] (None if the run is shorter).
    pub yaw_rate_at_3s_rad_s: Option<f64>,
    /// Lateral acceleration at t = 3 s [m/s^2].
    pub ay_at_3s_m_s2: Option<f64>,
    /// Path length covered by t = 3 s [m].
    pub distance_at_3s_m: Option<f64>,
    /// Global x at t = 3 s [m].
    pub x_at_3s_m: Option<f64>,
    /// Simulated time of the last row [s].
    pub final_t_s: f64,
    /// Rows with any non-finite value among the columns used here.
    pub nonfinite_rows: u64,
}

/// Running max of |v| that propagates NaN (f64::max would hide it); NaN when empty.
#[derive(Debug, Clone, Copy)]
struct MaxAbs(Option<f64>);

impl MaxAbs {
    fn push(&mut self, v: f64) {
        self.0 = Some(match self.0 {
            None => v.abs(),
            Some(m) if m.is_nan() || v.is_nan() => f64::NAN,
            Some(m) => m.max(v.abs()),
        });
    }
    fn get(self) -> f64 {
        self.0.unwrap_or(f64::NAN)
    }
}

/// y of a polyline of (x, y) points sorted by x, linearly interpolated, constant beyond
/// its ends.
pub fn path_y_at(path: &[[f64; 2]], x: f64) -> f64 {
    match path {
        [] => 0.0,
        [p] => p[1],
        _ => {
            if x <= path[0][0] {
                return path[0][1];
            }
            let last = path[path.len() - 1];
            if x >= last[0] {
                return last[1];
            }
            // First point with px > x; the segment is [i-1, i].
            let i = path.partition_point(|p| p[0] <= x).max(1);
            let (a, b) = (path[i - 1], path[i]);
            let dx = b[0] - a[0];
            if dx <= 0.0 {
                b[1]
            } else {
                a[1] + (b[1] - a[1]) * (x - a[0]) / dx
            }
        }
    }
}

/// Samples a desired path y(x) into the polyline [`SummaryInputs::reference_path`](super::SummaryInputs)
/// expects: points every `step_m` from x = 0 to `x_end_m` (both included). With the driver
/// crate: `sample_path(|x| geometry.lateral_m(x), geometry.end_x_m() + 100.0, 0.5)`.
pub fn sample_path(y_of_x: impl Fn(f64) -> f64, x_end_m: f64, step_m: f64) -> Vec<[f64; 2]> {
    if !(x_end_m.is_finite() && step_m.is_finite() && step_m > 0.0 && x_end_m >= 0.0) {
        return Vec::new();
    }
    let n = (x_end_m / step_m).ceil() as usize;
    (0..=n)
        .map(|i| {
            let x = (i as f64 * step_m).min(x_end_m);
            [x, y_of_x(x)]
        })
        .collect()
}

impl Metrics {
    /// The summary.json keys, in field order (the contract's six first).
    pub const KEYS: &'static [&'static str] = &[
        "rms_yaw_rate_error",
        "max_abs_yaw_rate_error",
        "max_abs_ay",
        "max_lateral_deviation_m",
        "max_sw_motor_torque_nm",
        "max_fw_motor_torque_nm",
        "lateral_deviation_reference",
        "max_abs_yaw_rate_rad_s",
        "max_abs_roll_rad",
        "max_abs_steer_wheel_angle_error_rad",
        "max_abs_road_wheel_angle_error_rad",
        "max_abs_afs_correction_rad",
        "max_abs_driver_torque_nm",
        "distance_m",
        "yaw_rate_at_3s_rad_s",
        "ay_at_3s_m_s2",
        "distance_at_3s_m",
        "x_at_3s_m",
        "final_t_s",
        "nonfinite_rows",
    ];

    /// Computes the metrics of `rows` against an optional reference path.
    pub fn compute(rows: &[SignalRow], reference_path: Option<&[[f64; 2]]>) -> Metrics {
        let mut acc = MetricsAcc::new(reference_path);
        for r in rows {
            acc.push(r);
        }
        acc.finish()
    }

    /// The `metrics` object (non-finite values become `null`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// Single-pass accumulation of [`Metrics`], so a run too long to hold in memory can be
/// measured by streaming its signals.csv (constant memory).
#[derive(Debug, Clone)]
pub struct MetricsAcc<'a> {
    path: Option<&'a [[f64; 2]]>,
    n: u64,
    sum_e2: f64,
    yaw_err: MaxAbs,
    ay: MaxAbs,
    dev: MaxAbs,
    sw: MaxAbs,
    fw: MaxAbs,
    yaw: MaxAbs,
    roll: MaxAbs,
    swa_err: MaxAbs,
    rwa_err: MaxAbs,
    afs: MaxAbs,
    driver: MaxAbs,
    dist: f64,
    prev_xy: Option<(f64, f64)>,
    at3: Option<(f64, f64, f64, f64)>,
    final_t: f64,
    nonfinite: u64,
}

impl<'a> MetricsAcc<'a> {
    /// An empty accumulator; deviations are measured against `reference_path` if given.
    pub fn new(reference_path: Option<&'a [[f64; 2]]>) -> Self {
        let m = MaxAbs(None);
        MetricsAcc {
            path: reference_path.filter(|p| !p.is_empty()),
            n: 0,
            sum_e2: 0.0,
            yaw_err: m,
            ay: m,
            dev: m,
            sw: m,
            fw: m,
            yaw: m,
            roll: m,
            swa_err: m,
            rwa_err: m,
            afs: m,
            driver: m,
            dist: 0.0,
            prev_xy: None,
            at3: None,
            final_t: f64::NAN,
            nonfinite: 0,
        }
    }

    /// Adds the next row (rows in time order).
    pub fn push(&mut self, r: &SignalRow) {
        let e = r.yaw_rate - r.yaw_rate_ref;
        self.n += 1;
        self.sum_e2 += e * e;
        self.yaw_err.push(e);
        self.ay.push(r.ay);
        self.dev.push(match self.path {
            Some(p) => r.y - path_y_at(p, r.x),
            None => r.y,
        });
        self.sw.push(r.sw_motor_torque);
        self.fw.push(r.fw_motor_torque);
        self.yaw.push(r.yaw_rate);
        self.roll.push(r.roll);
        self.swa_err
            .push(r.steer_wheel_angle - r.steer_wheel_angle_ref);
        self.rwa_err
            .push(r.road_wheel_angle - r.road_wheel_angle_ref);
        self.afs.push(r.afs_correction);
        self.driver.push(r.driver_torque);
        if let Some((x, y)) = self.prev_xy {
            self.dist += (r.x - x).hypot(r.y - y);
        }
        self.prev_xy = Some((r.x, r.y));
        if self.at3.is_none() && r.t >= PAPER_QUOTE_TIME_S - 1e-9 {
            self.at3 = Some((r.yaw_rate, r.ay, self.dist, r.x));
        }
        self.final_t = r.t;
        let used = [
            r.x,
            r.y,
            r.yaw_rate,
            r.yaw_rate_ref,
            r.ay,
            r.roll,
            r.sw_motor_torque,
            r.fw_motor_torque,
        ];
        if !used.iter().all(|v| v.is_finite()) {
            self.nonfinite += 1;
        }
    }

    /// The metrics of the rows pushed so far.
    pub fn finish(&self) -> Metrics {
        let empty = self.n == 0;
        Metrics {
            rms_yaw_rate_error: if empty {
                f64::NAN
            } else {
                (self.sum_e2 / self.n as f64).sqrt()
            },
            max_abs_yaw_rate_error: self.yaw_err.get(),
            max_abs_ay: self.ay.get(),
            max_lateral_deviation_m: self.dev.get(),
            max_sw_motor_torque_nm: self.sw.get(),
            max_fw_motor_torque_nm: self.fw.get(),
            lateral_deviation_reference: if self.path.is_some() {
                "driver_path"
            } else {
                "y=0"
            }
            .into(),
            max_abs_yaw_rate_rad_s: self.yaw.get(),
            max_abs_roll_rad: self.roll.get(),
            max_abs_steer_wheel_angle_error_rad: self.swa_err.get(),
            max_abs_road_wheel_angle_error_rad: self.rwa_err.get(),
            max_abs_afs_correction_rad: self.afs.get(),
            max_abs_driver_torque_nm: self.driver.get(),
            distance_m: if empty { f64::NAN } else { self.dist },
            yaw_rate_at_3s_rad_s: self.at3.map(|a| a.0),
            ay_at_3s_m_s2: self.at3.map(|a| a.1),
            distance_at_3s_m: self.at3.map(|a| a.2),
            x_at_3s_m: self.at3.map(|a| a.3),
            final_t_s: self.final_t,
            nonfinite_rows: self.nonfinite,
        }
    }
}
