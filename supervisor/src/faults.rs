//! Fault schedule, injection and reaction measurement (owned by the faults work).

use serde::Serialize;

/// One entry of the `faults` array of summary.json.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct FaultReport {
    /// Fault kind name.
    pub kind: String,
    /// Target name.
    pub target: String,
    /// Onset [s].
    pub start_s: f64,
    /// End [s]; None for permanent faults.
    pub end_s: Option<f64>,
    /// First time the ECU's state or monitoring reported it [s]; None if never.
    pub detected_s: Option<f64>,
    /// Degraded mode entered (EcuState name) or policy taken.
    pub reaction: String,
}
