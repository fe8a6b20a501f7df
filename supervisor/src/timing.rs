//! Timing statistics (owned by the runtime work): per-participant wake latency, execution
//! time, deadline misses, end-to-end latency and the host baseline.

use serde::Serialize;
use std::collections::BTreeMap;

/// Percentiles of one measured quantity [us].
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Median [us].
    pub p50: f64,
    /// 99th percentile [us].
    pub p99: f64,
    /// 99.9th percentile [us].
    pub p999: f64,
    /// Maximum [us].
    pub max: f64,
}

/// Timing of one participant.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ParticipantTiming {
    /// Wake latency (actual wake minus scheduled release).
    pub wake_latency_us: Percentiles,
    /// Execution time (wake to output published).
    pub exec_us: Percentiles,
    /// Cycles whose output came after the deadline.
    pub deadline_misses: u64,
}

/// The `timing` object of summary.json.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TimingReport {
    /// The host's own timer latency measured in the same run.
    pub host_baseline: Option<ParticipantTiming>,
    /// Per participant (`driver`, `plant`, `ecu`, `supervisor`).
    #[serde(flatten)]
    pub participants: BTreeMap<String, ParticipantTiming>,
    /// Sensor publish to command receipt at the plant.
    pub e2e_latency_us: Option<Percentiles>,
}
