//! Pass/fail criteria of a scenario (its `[criteria]` table), checked at the end of a run.
//!
//! Every key is optional; a scenario states only the limits it cares about. Each stated
//! criterion is reported in summary.json `criteria` with its value, limit and verdict; any
//! failure turns the result into `aborted` (exit status 1) with the failed criteria named in
//! `abort_reason`. A non-finite value always fails.
//!
//! ```toml
//! [criteria]
//! max_deadline_misses = 0
//! max_abs_ay_m_s2 = 6.0
//! max_lateral_deviation_m = 0.5
//! ```

use super::metrics::Metrics;
use crate::faults::FaultReport;
use crate::timing::TimingReport;
use serde::{Deserialize, Serialize};

/// The `[criteria]` table. Limits are upper bounds (`max_*`, `rms_*`) or lower bounds (`min_*`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// Deadline misses summed over all participants (host baseline excluded).
    pub max_deadline_misses: Option<u64>,
    /// Cycle records the recorder had to drop (channel full).
    pub max_dropped_records: Option<u64>,
    /// p99 of the end-to-end latency (sensor publish to command receipt) [us].
    pub max_e2e_latency_p99_us: Option<f64>,
    /// Max |yaw_rate - yaw_rate_ref| [rad/s].
    pub max_abs_yaw_rate_error_rad_s: Option<f64>,
    /// RMS of yaw_rate - yaw_rate_ref [rad/s].
    pub rms_yaw_rate_error_rad_s: Option<f64>,
    /// Max lateral deviation from the driver's path (or y = 0) [m].
    pub max_lateral_deviation_m: Option<f64>,
    /// Max |lateral acceleration| [m/s^2].
    pub max_abs_ay_m_s2: Option<f64>,
    /// Max |yaw rate| [rad/s].
    pub max_abs_yaw_rate_rad_s: Option<f64>,
    /// Max |roll angle| [rad].
    pub max_abs_roll_rad: Option<f64>,
    /// Max |steering-wheel motor torque| [N m].
    pub max_sw_motor_torque_nm: Option<f64>,
    /// Max |front-wheel motor torque| [N m].
    pub max_fw_motor_torque_nm: Option<f64>,
    /// Max |steering-wheel angle - reference| [rad].
    pub max_abs_steer_wheel_angle_error_rad: Option<f64>,
    /// Max |road-wheel angle - command| [rad].
    pub max_abs_road_wheel_angle_error_rad: Option<f64>,
    /// Least path length the car must cover [m] (it moved, it did not stop or spin).
    pub min_distance_m: Option<f64>,
    /// Least path length as a fraction of the scenario's speed times the simulated time of
    /// the run, V T [-]: the same check as `min_distance_m`, but it follows `--set
    /// vehicle.speed_kmh=...` and `--duration` (an absolute distance tuned to 100 km/h and 5 s
    /// fails every other speed and length).
    pub min_distance_fraction: Option<f64>,
    /// Every injected fault detected within this time of its onset [s] (undetected = fail).
    pub max_fault_detection_s: Option<f64>,
    /// Largest lateral deviation from the fault-free run of the same scenario after any
    /// fault's onset [m] (the corridor of a fail-operational system); needs the reference run.
    pub max_fault_deviation_m: Option<f64>,
}

/// A bad `[criteria]` entry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct CriteriaError {
    /// Dotted key, `criteria.<name>`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// The verdict on one criterion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriterionResult {
    /// The criterion's key in `[criteria]`.
    pub name: String,
    /// Measured value (null when not measurable).
    pub value: f64,
    /// The limit.
    pub limit: f64,
    /// `max` (value <= limit) or `min` (value >= limit).
    pub bound: &'static str,
    /// Verdict.
    pub passed: bool,
    /// False when the run could not measure the quantity (a wall-clock timing limit in a mode
    /// without wall clock): then it is reported, and passes, rather than failing every
    /// in-process run of a scenario that states it.
    pub measured: bool,
}

impl CriterionResult {
    /// One sentence for `abort_reason`.
    pub fn describe(&self) -> String {
        let op = if self.bound == "max" { ">" } else { "<" };
        if self.value.is_finite() {
            format!(
                "criterion {} failed: {} {op} limit {}",
                self.name,
                fmt_g(self.value),
                fmt_g(self.limit)
            )
        } else {
            format!(
                "criterion {} failed: value {} (limit {})",
                self.name,
                self.value,
                fmt_g(self.limit)
            )
        }
    }
}

fn fmt_g(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e6) {
        format!("{v:.4e}")
    } else {
        format!("{}", (v * 1e6).round() / 1e6)
    }
}

/// What the criteria are evaluated on.
pub struct EvalContext<'a> {
    /// Vehicle metrics of the run.
    pub metrics: &'a Metrics,
    /// Timing of the run.
    pub timing: &'a TimingReport,
    /// Faults of the run.
    pub faults: &'a [FaultReport],
    /// Records the recorder dropped.
    pub dropped_records: u64,
    /// The scenario's speed times the simulated time of the run [m] (NaN: unknown).
    pub nominal_distance_m: f64,
}

impl Criteria {
    /// Parses the `[criteria]` table of a scenario text (absent = no criteria) and validates it.
    pub fn from_scenario_toml(text: &str) -> Result<Criteria, CriteriaError> {
        if text.trim().is_empty() {
            return Ok(Criteria::default());
        }
        let value: toml::Table = toml::from_str(text).map_err(|e| CriteriaError {
            key: "criteria".into(),
            reason: format!("scenario does not parse: {e}"),
        })?;
        match value.get("criteria") {
            None => Ok(Criteria::default()),
            Some(toml::Value::Table(t)) => Self::from_table(t),
            Some(_) => Err(CriteriaError {
                key: "criteria".into(),
                reason: "must be a table".into(),
            }),
        }
    }

    /// Deserialises and validates a `[criteria]` table (for `sbw check`). Each entry is
    /// checked on its own, so an error names its key (`criteria.max_ay: unknown field ...`).
    pub fn from_table(table: &toml::Table) -> Result<Criteria, CriteriaError> {
        let parse = |t: toml::Table| -> Result<Criteria, toml::de::Error> {
            toml::Value::Table(t).try_into()
        };
        for (k, v) in table {
            let mut one = toml::Table::new();
            one.insert(k.clone(), v.clone());
            parse(one).map_err(|e| CriteriaError {
                key: format!("criteria.{k}"),
                reason: e.message().to_string(),
            })?;
        }
        let c = parse(table.clone()).map_err(|e| CriteriaError {
            key: "criteria".into(),
            reason: e.message().to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Every stated limit as (key, limit, bound), in declaration order.
    fn limits(&self) -> Vec<(&'static str, f64, &'static str)> {
        let mut v = Vec::new();
        let mut push = |k: &'static str, l: Option<f64>, b: &'static str| {
            if let Some(l) = l {
                v.push((k, l, b));
            }
        };
        push(
            "max_deadline_misses",
            self.max_deadline_misses.map(|x| x as f64),
            "max",
        );
        push(
            "max_dropped_records",
            self.max_dropped_records.map(|x| x as f64),
            "max",
        );
        push("max_e2e_latency_p99_us", self.max_e2e_latency_p99_us, "max");
        push(
            "max_abs_yaw_rate_error_rad_s",
            self.max_abs_yaw_rate_error_rad_s,
            "max",
        );
        push(
            "rms_yaw_rate_error_rad_s",
            self.rms_yaw_rate_error_rad_s,
            "max",
        );
        push(
            "max_lateral_deviation_m",
            self.max_lateral_deviation_m,
            "max",
        );
        push("max_abs_ay_m_s2", self.max_abs_ay_m_s2, "max");
        push("max_abs_yaw_rate_rad_s", self.max_abs_yaw_rate_rad_s, "max");
        push("max_abs_roll_rad", self.max_abs_roll_rad, "max");
        push("max_sw_motor_torque_nm", self.max_sw_motor_torque_nm, "max");
        push("max_fw_motor_torque_nm", self.max_fw_motor_torque_nm, "max");
        push(
            "max_abs_steer_wheel_angle_error_rad",
            self.max_abs_steer_wheel_angle_error_rad,
            "max",
        );
        push(
            "max_abs_road_wheel_angle_error_rad",
            self.max_abs_road_wheel_angle_error_rad,
            "max",
        );
        push("min_distance_m", self.min_distance_m, "min");
        push("min_distance_fraction", self.min_distance_fraction, "min");
        push("max_fault_detection_s", self.max_fault_detection_s, "max");
        push("max_fault_deviation_m", self.max_fault_deviation_m, "max");
        v
    }

    /// Checks that every stated limit is a finite number >= 0.
    pub fn validate(&self) -> Result<(), CriteriaError> {
        for (k, l, _) in self.limits() {
            if !l.is_finite() || l < 0.0 {
                return Err(CriteriaError {
                    key: format!("criteria.{k}"),
                    reason: format!("must be a finite number >= 0, got {l}"),
                });
            }
        }
        Ok(())
    }

    /// True if no criterion is stated.
    pub fn is_empty(&self) -> bool {
        self.limits().is_empty()
    }

    /// Evaluates every stated criterion.
    pub fn evaluate(&self, ctx: &EvalContext<'_>) -> Vec<CriterionResult> {
        let m = ctx.metrics;
        self.limits()
            .into_iter()
            .map(|(name, limit, bound)| {
                let value = match name {
                    "max_deadline_misses" => ctx
                        .timing
                        .participants
                        .values()
                        .map(|p| p.deadline_misses)
                        .sum::<u64>() as f64,
                    "max_dropped_records" => ctx.dropped_records as f64,
                    "max_e2e_latency_p99_us" => {
                        ctx.timing.e2e_latency_us.map_or(f64::NAN, |p| p.p99)
                    }
                    "max_abs_yaw_rate_error_rad_s" => m.max_abs_yaw_rate_error,
                    "rms_yaw_rate_error_rad_s" => m.rms_yaw_rate_error,
                    "max_lateral_deviation_m" => m.max_lateral_deviation_m,
                    "max_abs_ay_m_s2" => m.max_abs_ay,
                    "max_abs_yaw_rate_rad_s" => m.max_abs_yaw_rate_rad_s,
                    "max_abs_roll_rad" => m.max_abs_roll_rad,
                    "max_sw_motor_torque_nm" => m.max_sw_motor_torque_nm,
                    "max_fw_motor_torque_nm" => m.max_fw_motor_torque_nm,
                    "max_abs_steer_wheel_angle_error_rad" => m.max_abs_steer_wheel_angle_error_rad,
                    "max_abs_road_wheel_angle_error_rad" => m.max_abs_road_wheel_angle_error_rad,
                    "min_distance_m" => m.distance_m,
                    "min_distance_fraction" => m.distance_m / ctx.nominal_distance_m,
                    "max_fault_detection_s" => worst_detection_delay(ctx.faults),
                    "max_fault_deviation_m" => worst_fault_deviation(ctx.faults),
                    _ => f64::NAN,
                };
                // Only the e2e latency can be legitimately absent (no wall clock in the mode).
                let measured =
                    !(name == "max_e2e_latency_p99_us" && ctx.timing.e2e_latency_us.is_none());
                let passed = !measured
                    || value.is_finite()
                        && if bound == "max" {
                            value <= limit
                        } else {
                            value >= limit
                        };
                CriterionResult {
                    name: name.to_string(),
                    value,
                    limit,
                    bound,
                    passed,
                    measured,
                }
            })
            .collect()
    }
}

/// Largest peak deviation from the fault-free run over the faults [m]; NaN (a failed
/// criterion) when a fault has no reference figure, 0 when there are no faults.
fn worst_fault_deviation(faults: &[FaultReport]) -> f64 {
    let mut worst = 0.0f64;
    for f in faults {
        match f.peak_lateral_deviation_m {
            Some(d) => worst = worst.max(d),
            None => return f64::NAN,
        }
    }
    worst
}

/// Longest detection delay over the faults [s]; infinite if one was never detected; 0
/// when there are no faults.
fn worst_detection_delay(faults: &[FaultReport]) -> f64 {
    faults.iter().fold(0.0, |worst, f| match f.detected_s {
        Some(d) => worst.max(d - f.start_s),
        None => f64::INFINITY,
    })
}
