//! # driver: the scripted driver of sbw-cosim
//!
//! The driver is the third participant of a co-simulation, beside the plant and the ECU. In
//! every cycle it turns the scenario's `[driver]` section into a [`DriverCommand`]: the torque the
//! driver's hands put on the steering-wheel rim, the steering-wheel angle they aim for, and the
//! target speed. Three families of driver exist:
//!
//! * **torque profiles** (`torque-step`, `torque-ramp`, `torque-sine`, `torque-lane-change`,
//!   `table`/`csv` with `quantity = "torque"`): the torque is prescribed; it passes straight
//!   through (the paper's lane change, Fig. 17, is driven this way);
//! * **angle profiles** (`angle-step`, `angle-ramp`, `angle-sine`, `sine-with-dwell`,
//!   `table`/`csv` with `quantity = "angle"`): the steering-wheel angle is prescribed, as in
//!   test-track procedures, and the [`arm`] model turns it into torque against the measured angle;
//! * **path following** (`path-follow`): a closed-loop pure-pursuit driver ([`path`]) steers
//!   toward a single or ISO 3888-1 double lane change, again through the arm.
//!
//! ```
//! use bus_types::{PlantTruth, Tick};
//! use driver::{Driver, DriverConfig, DriverKind};
//! let cfg = DriverConfig {
//!     kind: Some(DriverKind::TorqueStep),
//!     amplitude_nm: Some(2.0),
//!     ramp_s: Some(0.2),
//!     ..Default::default()
//! };
//! let mut d = Driver::new(&cfg, 100.0 / 3.6, 7).unwrap();
//! let cmd = d.step(&Tick::step(100, 1_000_000), Some(&PlantTruth::default()));
//! assert!((cmd.driver_torque_nm - 1.0).abs() < 1e-12); // half-way up the 0.2 s ramp
//! ```
//!
//! Timing in the cycle (ARCHITECTURE.md): in cycle k the driver sees the `PlantTruth` of cycle
//! k-1 (none in cycle 0) and evaluates its profiles at `tick.time_s` = t_k; the plant applies the
//! command over [t_k, t_{k+1}]. `step` does no I/O, reads no clock, never allocates and is
//! deterministic for a given seed; a CSV file is read once, in [`Driver::new`].

pub mod arm;
pub mod config;
pub mod noise;
pub mod path;
pub mod profile;

pub use config::{
    AngleUnit, ConfigError, DriverConfig, DriverKind, LaneChangeShape, PathKind, Quantity,
    DEFAULT_ARM,
};

use arm::{ArmGains, DriverArm};
use bus_types::{DriverCommand, PlantTruth, Tick};
use noise::{NoiseConfig, TorqueNoise};
use path::{PathFollower, PathGeometry};
use profile::Profile;

/// Where the driver's intent comes from.
#[derive(Debug, Clone)]
pub(crate) enum Source {
    HandsOff,
    /// Torque profile [N m].
    Torque(Profile),
    /// Steering-wheel angle profile \[rad\].
    Angle(Profile),
    PathFollow(PathFollower),
}

/// A validated `[driver]` section.
#[derive(Debug, Clone)]
pub(crate) struct Program {
    pub kind: DriverKind,
    pub source: Source,
    pub arm: ArmGains,
    pub noise: NoiseConfig,
    pub speed_target_m_s: f64,
}

/// The driver.
#[derive(Debug, Clone)]
pub struct Driver {
    kind: DriverKind,
    source: Source,
    arm: DriverArm,
    noise: TorqueNoise,
    speed_target_m_s: f64,
}

impl Driver {
    /// Builds the driver; `speed_m_s` is the vehicle's initial speed, used as target speed
    /// unless `driver.speed_kmh` overrides it. `seed` seeds the torque noise.
    pub fn new(cfg: &DriverConfig, speed_m_s: f64, seed: u64) -> Result<Driver, ConfigError> {
        let p = cfg.compile(speed_m_s)?;
        Ok(Driver {
            kind: p.kind,
            source: p.source,
            arm: DriverArm::new(p.arm),
            noise: TorqueNoise::new(p.noise, seed),
            speed_target_m_s: p.speed_target_m_s,
        })
    }

    /// The driver model in use.
    pub fn kind(&self) -> DriverKind {
        self.kind
    }

    /// The target speed sent every cycle [m/s].
    pub fn speed_target_m_s(&self) -> f64 {
        self.speed_target_m_s
    }

    /// The desired path of a path-following driver (for plots and lateral-deviation metrics).
    pub fn path(&self) -> Option<&PathGeometry> {
        match &self.source {
            Source::PathFollow(f) => Some(&f.geometry),
            _ => None,
        }
    }

    /// One cycle: `truth` is the plant truth of the previous cycle (None in cycle 0).
    ///
    /// Without a usable measurement (cycle 0, or a non-finite angle, rate or pose) an angle or
    /// path driver applies no torque and keeps its integral; torque profiles need none.
    pub fn step(&mut self, tick: &Tick, truth: Option<&PlantTruth>) -> DriverCommand {
        let t = tick.time_s;
        let dt = tick.period_s();
        let measured = truth.and_then(|m| {
            (m.steer_wheel_angle_rad.is_finite() && m.steer_wheel_rate_rad_s.is_finite())
                .then_some(m)
        });
        let (torque, target) = match &mut self.source {
            Source::HandsOff => (0.0, 0.0),
            Source::Torque(p) => (p.value(t), 0.0),
            Source::Angle(p) => {
                let target = p.value(t);
                (self.arm_torque(target, measured, dt), target)
            }
            Source::PathFollow(f) => match measured.and_then(|m| f.steer_wheel_target_rad(m)) {
                Some(target) => (self.arm_torque(target, measured, dt), target),
                None => {
                    self.arm.forget_target();
                    (0.0, 0.0)
                }
            },
        };
        let torque = torque + self.noise.sample(dt);
        DriverCommand {
            // A non-finite time (a corrupted tick) must not become a non-finite torque.
            driver_torque_nm: if torque.is_finite() { torque } else { 0.0 },
            steer_wheel_angle_target_rad: if target.is_finite() { target } else { 0.0 },
            speed_target_m_s: self.speed_target_m_s,
        }
    }

    fn arm_torque(&mut self, target: f64, measured: Option<&PlantTruth>, dt: f64) -> f64 {
        match measured {
            Some(m) if target.is_finite() => self.arm.torque(
                target,
                m.steer_wheel_angle_rad,
                m.steer_wheel_rate_rad_s,
                dt,
            ),
            _ => {
                self.arm.forget_target();
                0.0
            }
        }
    }
}
