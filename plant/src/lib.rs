//! # plant: the vehicle and its steering hardware (skeleton; the plant work fills it in)
use bus_types::{ActuatorCommand, DriverCommand, PlantOutput, Tick};
use serde::Deserialize;

/// Scenario section `[vehicle]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Parameter set: "unladen", "laden" or a path to a parameter TOML file.
    #[serde(default = "default_params")]
    pub params: String,
    /// Initial (and target) speed [km/h].
    pub speed_kmh: f64,
    /// Road friction coefficient [-].
    #[serde(default = "default_mu")]
    pub mu: f64,
    /// Steering hardware: by-wire (motors) or conventional (mechanical column).
    #[serde(default)]
    pub steering: SteeringKind,
}
fn default_params() -> String {
    "unladen".into()
}
fn default_mu() -> f64 {
    0.9
}

/// Steering hardware.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SteeringKind {
    /// Steer-by-wire: steering-wheel and front-wheel subsystems with motors.
    #[default]
    Sbw,
    /// Mechanical: road-wheel angle = steering-wheel angle / OSR.
    Conventional,
}

/// A configuration error naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigError {
    /// Dotted key, e.g. `vehicle.mu`.
    pub key: String,
    /// Why it is wrong.
    pub reason: String,
}

/// The plant.
pub struct Plant {}

impl Plant {
    /// Builds the plant in straight-line steady state at the configured speed.
    pub fn new(_cfg: &PlantConfig, _seed: u64) -> Result<Plant, ConfigError> {
        unimplemented!("plant work in progress")
    }
    /// One cycle (see bus-types docs for the data flow).
    pub fn step(&mut self, _tick: &Tick, _driver: &DriverCommand, _act: &ActuatorCommand) -> PlantOutput {
        unimplemented!("plant work in progress")
    }
}
