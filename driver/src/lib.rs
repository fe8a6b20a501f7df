//! # driver: the scripted driver (skeleton; the driver work fills it in)
use bus_types::{DriverCommand, PlantTruth, Tick};
use serde::Deserialize;

/// Scenario section `[driver]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DriverConfig {
    /// Profile kind.
    pub kind: String,
}

/// A configuration error naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigError {
    /// Dotted key, e.g. `driver.amplitude_nm`.
    pub key: String,
    /// Why it is wrong.
    pub reason: String,
}

/// The driver.
pub struct Driver {}

impl Driver {
    /// Builds the driver; `speed_m_s` is the vehicle's initial (target) speed.
    pub fn new(_cfg: &DriverConfig, _speed_m_s: f64, _seed: u64) -> Result<Driver, ConfigError> {
        unimplemented!("driver work in progress")
    }
    /// One cycle: `truth` is the plant truth of the previous cycle (None in cycle 0).
    pub fn step(&mut self, _tick: &Tick, _truth: Option<&PlantTruth>) -> DriverCommand {
        unimplemented!("driver work in progress")
    }
}
