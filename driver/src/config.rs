//! The `[driver]` scenario section: what the user writes, and its validation.
//!
//! The section is one flat table selected by `kind`, so that a scenario reads like a test sheet
//! (`kind = "angle-step"`, `amplitude_deg = 125`, `hold_s = 1`) and `--set driver.hold_s=2` works
//! on any key. Because the table is flat, each kind declares which keys it takes; a key that the
//! chosen kind does not use is an error (a misspelt or misplaced parameter must never be silently
//! ignored), and so is a missing required key. Every error names its dotted key.
//!
//! Validation turns the table into a `Program`: typed, SI-unit, ready to step.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::arm::ArmGains;
use crate::noise::NoiseConfig;
use crate::path::{PathFollower, PathGeometry, PurePursuit};
use crate::profile::{Profile, Table};
use crate::{Program, Source};

/// A configuration error naming the key (`driver.amplitude_nm`): the workspace's one key-error type.
pub use bus_types::KeyError as ConfigError;

/// A problem with key `driver.<key>`.
fn driver_error(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError {
        key: format!("driver.{key}"),
        reason: reason.into(),
    }
}

/// Which driver model runs (`driver.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriverKind {
    /// Hands off the wheel: zero torque (free response, self-centring tests).
    HandsOff,
    /// Driver torque step with linear ramp up, hold and linear release.
    TorqueStep,
    /// Driver torque ramp at a constant rate, optionally up to a final value.
    TorqueRamp,
    /// Sinusoidal driver torque.
    TorqueSine,
    /// Single lane change by driver torque (the paper's Fig. 17 input, parametrised).
    TorqueLaneChange,
    /// Steering-wheel angle step with ramp, hold and release (the paper's 125 deg, 1 s test).
    AngleStep,
    /// Steering-wheel angle ramp (e.g. the 13.5 deg/s slowly increasing steer of FMVSS 126).
    AngleRamp,
    /// Sinusoidal steering-wheel angle.
    AngleSine,
    /// NHTSA FMVSS 126 sine with dwell (steering-wheel angle).
    SineWithDwell,
    /// Piecewise-linear table of torque or angle against time.
    Table,
    /// Piecewise-linear torque or angle read from a CSV file (t, value).
    Csv,
    /// Closed-loop pure-pursuit driver following a lane-change path.
    PathFollow,
}

impl DriverKind {
    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            DriverKind::HandsOff => "hands-off",
            DriverKind::TorqueStep => "torque-step",
            DriverKind::TorqueRamp => "torque-ramp",
            DriverKind::TorqueSine => "torque-sine",
            DriverKind::TorqueLaneChange => "torque-lane-change",
            DriverKind::AngleStep => "angle-step",
            DriverKind::AngleRamp => "angle-ramp",
            DriverKind::AngleSine => "angle-sine",
            DriverKind::SineWithDwell => "sine-with-dwell",
            DriverKind::Table => "table",
            DriverKind::Csv => "csv",
            DriverKind::PathFollow => "path-follow",
        }
    }

    /// Every key a `[driver]` table of this kind takes: its profile keys, the arm's where an
    /// angle becomes a torque (`quantity` decides for tables and CSV files), then the common
    /// ones. The scenario checker suggests spellings from this list.
    pub fn keys_taken(self, quantity: Option<Quantity>) -> Vec<&'static str> {
        // The arm exists only where an angle has to become a torque.
        let takes_arm = match self {
            DriverKind::AngleStep
            | DriverKind::AngleRamp
            | DriverKind::AngleSine
            | DriverKind::SineWithDwell
            | DriverKind::PathFollow => true,
            DriverKind::Table | DriverKind::Csv => quantity == Some(Quantity::Angle),
            _ => false,
        };
        let mut takes: Vec<&'static str> = self.profile_keys().to_vec();
        if takes_arm {
            takes.extend_from_slice(ARM_KEYS);
        }
        takes.extend_from_slice(COMMON_KEYS);
        takes
    }

    /// Profile keys this kind accepts (besides the common and arm keys).
    fn profile_keys(self) -> &'static [&'static str] {
        match self {
            DriverKind::HandsOff => &[],
            DriverKind::TorqueStep => &["amplitude_nm", "start_s", "ramp_s", "hold_s", "release_s"],
            DriverKind::AngleStep => &["amplitude_deg", "start_s", "ramp_s", "hold_s", "release_s"],
            DriverKind::TorqueRamp => &["rate_nm_s", "amplitude_nm", "start_s"],
            DriverKind::AngleRamp => &["rate_deg_s", "amplitude_deg", "start_s"],
            DriverKind::TorqueSine => &["amplitude_nm", "frequency_hz", "start_s", "cycles"],
            DriverKind::AngleSine => &["amplitude_deg", "frequency_hz", "start_s", "cycles"],
            DriverKind::TorqueLaneChange => {
                &["amplitude_nm", "period_s", "start_s", "shape", "ramp_s"]
            }
            DriverKind::SineWithDwell => &["amplitude_deg", "frequency_hz", "dwell_s", "start_s"],
            DriverKind::Table => &["quantity", "points", "angle_unit"],
            DriverKind::Csv => &["quantity", "file", "angle_unit"],
            DriverKind::PathFollow => &[
                "path",
                "offset_m",
                "length_m",
                "start_x_m",
                "preview_s",
                "min_preview_m",
                "wheelbase_m",
                "cg_to_rear_axle_m",
                "steering_ratio",
                "max_steer_wheel_angle_deg",
            ],
        }
    }
}

/// What a table or CSV profile prescribes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quantity {
    /// Driver torque [N m], passed straight to the wheel.
    Torque,
    /// Steering-wheel angle target, turned into torque by the arm model.
    Angle,
}

/// Unit of angle values in tables and CSV files.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AngleUnit {
    /// Degrees (default, as test sheets are written).
    #[default]
    Deg,
    /// Radians (as recorded signals are written).
    Rad,
}

/// Shape of the torque lane change.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LaneChangeShape {
    /// One full period of a sine: left, then right, then back to zero.
    #[default]
    Sine,
    /// Two opposite trapezoidal pulses of half a period each, with linear ramps.
    PulsePair,
}

/// Which path the path-following driver steers along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PathKind {
    /// One smooth lateral shift of `offset_m` over `length_m`.
    SingleLaneChange,
    /// ISO 3888-1 double lane change centreline (sections 15/30/25/25/15/15 m).
    DoubleLaneChange,
}

/// Scenario section `[driver]`. See docs/driver.md for each kind's keys; angles in degrees,
/// torques in N m, times in s. Only `kind` and the kind's required keys must be given.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DriverConfig {
    /// Driver model.
    pub kind: Option<DriverKind>,

    // ---- common to every kind
    /// Target speed [km/h] sent to the plant's speed controller; default: the vehicle's
    /// initial speed.
    pub speed_kmh: Option<f64>,
    /// Standard deviation of Gaussian torque noise added to the output [N m]; default 0.
    pub torque_noise_sigma_nm: Option<f64>,
    /// Bandwidth of the torque noise (first-order low-pass) \[Hz\]; default 0 = white per cycle.
    pub torque_noise_cutoff_hz: Option<f64>,

    // ---- time profiles
    /// Torque amplitude, step height or final value [N m] (signed, positive = left).
    pub amplitude_nm: Option<f64>,
    /// Steering-wheel angle amplitude, step height or final value \[deg\] (signed, positive = left).
    pub amplitude_deg: Option<f64>,
    /// Time the profile begins \[s\]; default 0.
    pub start_s: Option<f64>,
    /// Rise time of a step, or edge time of a pulse \[s\]; step default 0.1 s.
    pub ramp_s: Option<f64>,
    /// Hold time of a step at full value \[s\]; default: held to the end of the run.
    pub hold_s: Option<f64>,
    /// Fall time of a step back to zero \[s\]; default = `ramp_s`.
    pub release_s: Option<f64>,
    /// Torque ramp rate [N m/s] (signed).
    pub rate_nm_s: Option<f64>,
    /// Angle ramp rate [deg/s] (signed).
    pub rate_deg_s: Option<f64>,
    /// Sine frequency \[Hz\] (sine-with-dwell default 0.7 Hz).
    pub frequency_hz: Option<f64>,
    /// Number of sine periods, a multiple of 0.5 so the sine ends at zero; default: continuous.
    pub cycles: Option<f64>,
    /// Duration of the torque lane change \[s\].
    pub period_s: Option<f64>,
    /// Shape of the torque lane change; default `sine`.
    pub shape: Option<LaneChangeShape>,
    /// Dwell at the second peak of the sine with dwell \[s\]; default 0.5 s.
    pub dwell_s: Option<f64>,
    /// Table/CSV: torque or angle.
    pub quantity: Option<Quantity>,
    /// Table: `[[t_s, value], ...]`, strictly increasing time.
    pub points: Option<Vec<[f64; 2]>>,
    /// CSV file with `t,value` rows (an optional header row; `#` comments).
    pub file: Option<PathBuf>,
    /// Table/CSV angle unit; default `deg`.
    pub angle_unit: Option<AngleUnit>,

    // ---- path following
    /// Path shape.
    pub path: Option<PathKind>,
    /// Lateral offset of the (first) lane change, positive = left \[m\]; default 3.5 m.
    pub offset_m: Option<f64>,
    /// Single lane change: length of the lateral transition \[m\]; default 60 m.
    pub length_m: Option<f64>,
    /// Global x where the path's first section begins \[m\]; default 20 m.
    pub start_x_m: Option<f64>,
    /// Preview (look-ahead) time \[s\]; look-ahead distance = max(min_preview_m, preview_s * vx).
    /// Default 0.3 s.
    pub preview_s: Option<f64>,
    /// Minimum look-ahead distance \[m\]; default 5 m.
    pub min_preview_m: Option<f64>,
    /// The driver's idea of the wheelbase \[m\]; default 2.662 m (paper Table 4).
    pub wheelbase_m: Option<f64>,
    /// The driver's idea of the CG-to-rear-axle distance \[m\]; default 1.4373 m (paper Table 4, unladen).
    pub cg_to_rear_axle_m: Option<f64>,
    /// Steering-wheel to road-wheel ratio the driver assumes [-]; default 17.4 (paper OSR).
    pub steering_ratio: Option<f64>,
    /// Largest steering-wheel angle the driver will command \[deg\]; default 360.
    pub max_steer_wheel_angle_deg: Option<f64>,

    // ---- driver arm (angle kinds and path-follow)
    /// Arm stiffness [N m/rad]; default 60.
    pub arm_kp_nm_rad: Option<f64>,
    /// Arm damping [N m s/rad]; default 1.5.
    pub arm_kd_nm_s_rad: Option<f64>,
    /// Arm integral gain [N m/(rad s)]; default 300.
    pub arm_ki_nm_rad_s: Option<f64>,
    /// Largest torque the driver applies [N m]; default 15.
    pub arm_torque_limit_nm: Option<f64>,
}

const COMMON_KEYS: &[&str] = &[
    "speed_kmh",
    "torque_noise_sigma_nm",
    "torque_noise_cutoff_hz",
];
const ARM_KEYS: &[&str] = &[
    "arm_kp_nm_rad",
    "arm_kd_nm_s_rad",
    "arm_ki_nm_rad_s",
    "arm_torque_limit_nm",
];

/// Default arm gains (docs/driver.md, "Driver arm").
pub const DEFAULT_ARM: ArmGains = ArmGains {
    kp_nm_rad: 60.0,
    kd_nm_s_rad: 1.5,
    ki_nm_rad_s: 300.0,
    torque_limit_nm: 15.0,
};

impl DriverConfig {
    /// The keys that are set, by name (used to reject keys the chosen kind does not take).
    fn set_keys(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        macro_rules! chk {
            ($($f:ident),*) => { $( if self.$f.is_some() { v.push(stringify!($f)); } )* };
        }
        chk!(
            speed_kmh,
            torque_noise_sigma_nm,
            torque_noise_cutoff_hz,
            amplitude_nm,
            amplitude_deg,
            start_s,
            ramp_s,
            hold_s,
            release_s,
            rate_nm_s,
            rate_deg_s,
            frequency_hz,
            cycles,
            period_s,
            shape,
            dwell_s,
            quantity,
            points,
            file,
            angle_unit,
            path,
            offset_m,
            length_m,
            start_x_m,
            preview_s,
            min_preview_m,
            wheelbase_m,
            cg_to_rear_axle_m,
            steering_ratio,
            max_steer_wheel_angle_deg,
            arm_kp_nm_rad,
            arm_kd_nm_s_rad,
            arm_ki_nm_rad_s,
            arm_torque_limit_nm
        );
        v
    }

    /// Makes a relative `file` relative to `base_dir` (the scenario file's folder). The
    /// supervisor calls this after parsing, so a scenario can name `inputs/torque.csv`.
    pub fn resolve_paths(&mut self, base_dir: &Path) {
        if let Some(f) = &self.file {
            if f.is_relative() {
                self.file = Some(base_dir.join(f));
            }
        }
    }

    /// Checks the section without building a driver (loads a CSV file to check it).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.compile(0.0).map(|_| ())
    }

    /// Validates and builds the typed program. `speed_m_s` is the vehicle's initial speed.
    pub(crate) fn compile(&self, speed_m_s: f64) -> Result<Program, ConfigError> {
        let kind = self.kind.ok_or_else(|| {
            driver_error("kind", "missing; one of hands-off, torque-step, torque-ramp, torque-sine, torque-lane-change, angle-step, angle-ramp, angle-sine, sine-with-dwell, table, csv, path-follow")
        })?;
        let takes = kind.keys_taken(self.quantity);
        if let Some(key) = self.set_keys().into_iter().find(|k| !takes.contains(k)) {
            return Err(driver_error(
                key,
                format!(
                    "not a parameter of kind \"{}\" (it takes: {})",
                    kind.name(),
                    takes.join(", ")
                ),
            ));
        }

        let speed_target_m_s = match self.speed_kmh {
            Some(v) => non_negative("speed_kmh", v)? / 3.6,
            None => {
                if !(speed_m_s.is_finite() && speed_m_s >= 0.0) {
                    return Err(driver_error(
                        "speed_kmh",
                        format!("the vehicle's initial speed {speed_m_s} m/s is not a finite, non-negative number"),
                    ));
                }
                speed_m_s
            }
        };
        let noise = NoiseConfig {
            sigma_nm: non_negative(
                "torque_noise_sigma_nm",
                self.torque_noise_sigma_nm.unwrap_or(0.0),
            )?,
            cutoff_hz: non_negative(
                "torque_noise_cutoff_hz",
                self.torque_noise_cutoff_hz.unwrap_or(0.0),
            )?,
        };
        let arm = ArmGains {
            kp_nm_rad: non_negative(
                "arm_kp_nm_rad",
                self.arm_kp_nm_rad.unwrap_or(DEFAULT_ARM.kp_nm_rad),
            )?,
            kd_nm_s_rad: non_negative(
                "arm_kd_nm_s_rad",
                self.arm_kd_nm_s_rad.unwrap_or(DEFAULT_ARM.kd_nm_s_rad),
            )?,
            ki_nm_rad_s: non_negative(
                "arm_ki_nm_rad_s",
                self.arm_ki_nm_rad_s.unwrap_or(DEFAULT_ARM.ki_nm_rad_s),
            )?,
            torque_limit_nm: positive(
                "arm_torque_limit_nm",
                self.arm_torque_limit_nm
                    .unwrap_or(DEFAULT_ARM.torque_limit_nm),
            )?,
        };

        let start_s = non_negative("start_s", self.start_s.unwrap_or(0.0))?;
        let source = match kind {
            DriverKind::HandsOff => Source::HandsOff,
            DriverKind::TorqueStep => {
                let a = finite("amplitude_nm", req(self.amplitude_nm, "amplitude_nm")?)?;
                Source::Torque(self.step_profile(a, start_s)?)
            }
            DriverKind::AngleStep => {
                let a = finite("amplitude_deg", req(self.amplitude_deg, "amplitude_deg")?)?;
                Source::Angle(self.step_profile(a.to_radians(), start_s)?)
            }
            DriverKind::TorqueRamp => {
                let rate = nonzero("rate_nm_s", req(self.rate_nm_s, "rate_nm_s")?)?;
                Source::Torque(ramp_profile(
                    rate,
                    self.amplitude_nm,
                    "amplitude_nm",
                    start_s,
                    1.0,
                )?)
            }
            DriverKind::AngleRamp => {
                let rate = nonzero("rate_deg_s", req(self.rate_deg_s, "rate_deg_s")?)?;
                Source::Angle(ramp_profile(
                    rate,
                    self.amplitude_deg,
                    "amplitude_deg",
                    start_s,
                    1f64.to_radians(),
                )?)
            }
            DriverKind::TorqueSine => {
                let a = finite("amplitude_nm", req(self.amplitude_nm, "amplitude_nm")?)?;
                Source::Torque(self.sine_profile(a, start_s)?)
            }
            DriverKind::AngleSine => {
                let a = finite("amplitude_deg", req(self.amplitude_deg, "amplitude_deg")?)?;
                Source::Angle(self.sine_profile(a.to_radians(), start_s)?)
            }
            DriverKind::TorqueLaneChange => {
                let amplitude = finite("amplitude_nm", req(self.amplitude_nm, "amplitude_nm")?)?;
                let period_s = positive("period_s", req(self.period_s, "period_s")?)?;
                match self.shape.unwrap_or_default() {
                    LaneChangeShape::Sine => {
                        if self.ramp_s.is_some() {
                            return Err(driver_error(
                                "ramp_s",
                                "only used with shape = \"pulse-pair\"",
                            ));
                        }
                        Source::Torque(Profile::Sine {
                            amplitude,
                            frequency_hz: 1.0 / period_s,
                            start_s,
                            end_s: start_s + period_s,
                        })
                    }
                    LaneChangeShape::PulsePair => {
                        let ramp_s = non_negative("ramp_s", self.ramp_s.unwrap_or(period_s / 8.0))?;
                        if ramp_s > period_s / 4.0 {
                            return Err(driver_error(
                                "ramp_s",
                                format!(
                                    "{ramp_s} s is longer than a quarter of period_s ({} s)",
                                    period_s / 4.0
                                ),
                            ));
                        }
                        Source::Torque(Profile::PulsePair {
                            amplitude,
                            start_s,
                            period_s,
                            ramp_s,
                        })
                    }
                }
            }
            DriverKind::SineWithDwell => {
                let a = nonzero("amplitude_deg", req(self.amplitude_deg, "amplitude_deg")?)?;
                Source::Angle(Profile::SineWithDwell {
                    amplitude: a.to_radians(),
                    frequency_hz: positive("frequency_hz", self.frequency_hz.unwrap_or(0.7))?,
                    dwell_s: non_negative("dwell_s", self.dwell_s.unwrap_or(0.5))?,
                    start_s,
                })
            }
            DriverKind::Table => {
                let quantity = req(self.quantity, "quantity")?;
                let points = req(self.points.as_ref(), "points")?;
                let scale = self.value_scale(quantity)?;
                let table = Table::new(points.iter().map(|p| (p[0], p[1] * scale)).collect())
                    .map_err(|(i, why)| driver_error(&format!("points[{i}]"), why))?;
                quantity_source(quantity, Profile::Table(table))
            }
            DriverKind::Csv => {
                let quantity = req(self.quantity, "quantity")?;
                let file = req(self.file.as_ref(), "file")?;
                let scale = self.value_scale(quantity)?;
                let table = load_csv(file, scale).map_err(|reason| driver_error("file", reason))?;
                quantity_source(quantity, Profile::Table(table))
            }
            DriverKind::PathFollow => Source::PathFollow(self.path_follower()?),
        };
        Ok(Program {
            kind,
            source,
            arm,
            noise,
            speed_target_m_s,
        })
    }

    fn value_scale(&self, quantity: Quantity) -> Result<f64, ConfigError> {
        Ok(match (quantity, self.angle_unit) {
            (Quantity::Torque, Some(_)) => {
                return Err(driver_error(
                    "angle_unit",
                    "only used with quantity = \"angle\"",
                ))
            }
            (Quantity::Torque, None) => 1.0,
            (Quantity::Angle, u) => match u.unwrap_or_default() {
                AngleUnit::Deg => 1f64.to_radians(),
                AngleUnit::Rad => 1.0,
            },
        })
    }

    fn step_profile(&self, amplitude: f64, start_s: f64) -> Result<Profile, ConfigError> {
        let ramp_s = non_negative("ramp_s", self.ramp_s.unwrap_or(0.1))?;
        let hold_s = match self.hold_s {
            Some(h) => non_negative("hold_s", h)?,
            None => f64::INFINITY,
        };
        if self.release_s.is_some() && self.hold_s.is_none() {
            return Err(driver_error(
                "release_s",
                "needs hold_s (without it the step is held to the end)",
            ));
        }
        let release_s = non_negative("release_s", self.release_s.unwrap_or(ramp_s))?;
        Ok(Profile::Step {
            amplitude,
            start_s,
            ramp_s,
            hold_s,
            release_s,
        })
    }

    fn sine_profile(&self, amplitude: f64, start_s: f64) -> Result<Profile, ConfigError> {
        let frequency_hz = positive("frequency_hz", req(self.frequency_hz, "frequency_hz")?)?;
        let end_s = match self.cycles {
            None => f64::INFINITY,
            Some(c) => {
                let c = positive("cycles", c)?;
                if (2.0 * c).fract() != 0.0 {
                    return Err(driver_error(
                        "cycles",
                        format!("{c} is not a multiple of 0.5, so the sine would end with a jump"),
                    ));
                }
                start_s + c / frequency_hz
            }
        };
        Ok(Profile::Sine {
            amplitude,
            frequency_hz,
            start_s,
            end_s,
        })
    }

    fn path_follower(&self) -> Result<PathFollower, ConfigError> {
        let kind = req(self.path, "path")?;
        let offset_m = finite("offset_m", self.offset_m.unwrap_or(3.5))?;
        let start_x_m = finite("start_x_m", self.start_x_m.unwrap_or(20.0))?;
        let geometry = match kind {
            PathKind::SingleLaneChange => PathGeometry::SingleLaneChange {
                start_x_m,
                length_m: positive("length_m", self.length_m.unwrap_or(60.0))?,
                offset_m,
            },
            PathKind::DoubleLaneChange => {
                if self.length_m.is_some() {
                    return Err(driver_error(
                        "length_m",
                        "the ISO 3888-1 section lengths are fixed; length_m is for single-lane-change",
                    ));
                }
                PathGeometry::DoubleLaneChange {
                    start_x_m,
                    offset_m,
                }
            }
        };
        let wheelbase_m = positive("wheelbase_m", self.wheelbase_m.unwrap_or(2.662))?;
        let cg_to_rear_axle_m = non_negative(
            "cg_to_rear_axle_m",
            self.cg_to_rear_axle_m.unwrap_or(1.4373),
        )?;
        if cg_to_rear_axle_m > wheelbase_m {
            return Err(driver_error(
                "cg_to_rear_axle_m",
                "is larger than wheelbase_m",
            ));
        }
        let pursuit = PurePursuit {
            preview_s: non_negative("preview_s", self.preview_s.unwrap_or(0.3))?,
            min_preview_m: positive("min_preview_m", self.min_preview_m.unwrap_or(5.0))?,
            wheelbase_m,
            cg_to_rear_axle_m,
            steering_ratio: positive("steering_ratio", self.steering_ratio.unwrap_or(17.4))?,
            max_steer_wheel_angle_rad: positive(
                "max_steer_wheel_angle_deg",
                self.max_steer_wheel_angle_deg.unwrap_or(360.0),
            )?
            .to_radians(),
        };
        Ok(PathFollower { geometry, pursuit })
    }
}

fn quantity_source(q: Quantity, p: Profile) -> Source {
    match q {
        Quantity::Torque => Source::Torque(p),
        Quantity::Angle => Source::Angle(p),
    }
}

fn ramp_profile(
    rate: f64,
    final_value: Option<f64>,
    final_key: &str,
    start_s: f64,
    scale: f64,
) -> Result<Profile, ConfigError> {
    let limit = match final_value {
        None => None,
        Some(v) => {
            let v = nonzero(final_key, v)?;
            if v.signum() != rate.signum() {
                return Err(driver_error(
                    final_key,
                    "has the opposite sign of the ramp rate, so it is never reached",
                ));
            }
            Some(v * scale)
        }
    };
    Ok(Profile::Ramp {
        rate: rate * scale,
        start_s,
        limit,
    })
}

fn req<T>(v: Option<T>, key: &str) -> Result<T, ConfigError> {
    v.ok_or_else(|| driver_error(key, "missing (required by this kind)"))
}

fn finite(key: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(driver_error(key, format!("{v} is not a finite number")))
    }
}

fn nonzero(key: &str, v: f64) -> Result<f64, ConfigError> {
    let v = finite(key, v)?;
    if v == 0.0 {
        Err(driver_error(key, "must not be zero"))
    } else {
        Ok(v)
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, ConfigError> {
    let v = finite(key, v)?;
    if v < 0.0 {
        Err(driver_error(key, format!("{v} is negative")))
    } else {
        Ok(v)
    }
}

fn positive(key: &str, v: f64) -> Result<f64, ConfigError> {
    let v = finite(key, v)?;
    if v <= 0.0 {
        Err(driver_error(key, format!("{v} must be positive")))
    } else {
        Ok(v)
    }
}

/// Reads a `t,value` CSV file into a table; values are multiplied by `scale` (deg -> rad).
/// Errors name the file and the 1-based line.
fn load_csv(file: &Path, scale: f64) -> Result<Table, String> {
    let shown = file.display();
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(file)
        .map_err(|e| format!("{shown}: cannot open: {}", io_reason(&e)))?;
    let mut points = Vec::new();
    let mut lines = Vec::new();
    let mut first = true;
    for rec in rdr.records() {
        let rec = rec.map_err(|e| format!("{shown}: {e}"))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        if rec.len() < 2 {
            return Err(format!(
                "{shown}: line {line}: expected two columns t,value, found {}",
                rec.len()
            ));
        }
        let t = rec[0].parse::<f64>();
        let v = rec[1].parse::<f64>();
        match (t, v) {
            (Ok(t), Ok(v)) => {
                points.push((t, v * scale));
                lines.push(line);
            }
            // A first row that is not numeric is a header (e.g. "t,driver_torque").
            _ if first => {}
            _ => {
                return Err(format!(
                    "{shown}: line {line}: expected numbers t,value, found \"{},{}\"",
                    &rec[0], &rec[1]
                ))
            }
        }
        first = false;
    }
    Table::new(points).map_err(|(i, why)| match lines.get(i) {
        Some(line) => format!("{shown}: line {line}: {why}"),
        None => format!("{shown}: {why}"),
    })
}

fn io_reason(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::Io(io) => io.to_string(),
        _ => e.to_string(),
    }
}
