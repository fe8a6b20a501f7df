//! # ecu: the steering controller (skeleton; the ECU work fills it in)
use bus_types::{ActuatorCommand, EcuMode, SensorSample, Tick};
use serde::Deserialize;

/// Scenario section `[ecu]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EcuConfig {
    /// Controller set: "sbw-afs", "sbw", "conventional", "open-loop".
    #[serde(default = "default_mode")]
    pub mode: String,
}
fn default_mode() -> String {
    "sbw-afs".into()
}

/// A configuration error naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ConfigError {
    /// Dotted key, e.g. `ecu.mode`.
    pub key: String,
    /// Why it is wrong.
    pub reason: String,
}

/// The ECU.
pub struct Ecu {
    _mode: EcuMode,
}

impl Ecu {
    /// Builds the ECU.
    pub fn new(_cfg: &EcuConfig) -> Result<Ecu, ConfigError> {
        unimplemented!("ecu work in progress")
    }
    /// One cycle: `sensors` is the newest sample received (None if nothing arrived).
    pub fn step(&mut self, _tick: &Tick, _sensors: Option<&SensorSample>) -> ActuatorCommand {
        unimplemented!("ecu work in progress")
    }
}
